"""Templates of the control plugins: copy one, rename it, fill it in (docs/adding-a-plugin.md)."""
