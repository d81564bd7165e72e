"""Controllers, one family per module, all behind :class:`~mpc_landing.control.base.Controller`."""
