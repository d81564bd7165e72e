"""System identification: ARX least squares, RLS with forgetting (Alg. 2), step-response fits."""
