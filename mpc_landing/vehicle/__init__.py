"""Vehicles behind one interface: the types (base.py) and the live links."""
