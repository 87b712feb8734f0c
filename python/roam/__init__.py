"""roam for Python: the checkpoint policy (policy.py); the Gymnasium package fills this in."""
