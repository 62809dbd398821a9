"""Using a trained model: predictions on your own or TrajNet files, exported models, pictures."""
