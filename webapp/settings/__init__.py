"""Settings per environment: base, local (the embedded default), production, test."""
