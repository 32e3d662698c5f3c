"""Reading and writing operator recordings and results."""
