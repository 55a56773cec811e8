"""Detection: datasets, evaluation, the classical baseline and DiffDDet (no Qt)."""
