"""Readers and writers of recordings and demonstrations."""
