"""Figures from results (matplotlib, imported only when plotting)."""
