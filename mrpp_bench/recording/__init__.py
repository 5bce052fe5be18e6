"""Rerun recordings and matplotlib figures of episodes (optional extra `record`)."""
