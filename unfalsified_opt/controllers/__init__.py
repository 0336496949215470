"""Controller families: laws u = K_θ(r, y), each with θ passed in explicitly."""
