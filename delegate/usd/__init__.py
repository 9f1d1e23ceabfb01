"""USD input: opening stages and the scene delegate (the only code that reads USD)."""
