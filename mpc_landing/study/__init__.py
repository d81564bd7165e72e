"""Experiment studies: configs -> seeded trials on a process pool -> a resumable ledger."""
