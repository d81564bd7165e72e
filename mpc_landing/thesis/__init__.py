"""The thesis's tables and studies: reproduction, the controller comparison, axis simulations."""
