"""Analysis: sweep tables and plots, the report reproduction."""
