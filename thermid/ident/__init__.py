"""System identification: fit problems over lake days and simulator models (thesis Ch. 3-4)."""
