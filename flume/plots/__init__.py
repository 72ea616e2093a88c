"""Figures by subject (matplotlib, Agg backend); each module holds the figures of one stage."""
