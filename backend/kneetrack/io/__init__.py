"""Readers and writers. Algorithm modules never import from here."""
