"""Analytic reference solutions for particle-level DEM verification (Chung & Ooi 2011)."""
