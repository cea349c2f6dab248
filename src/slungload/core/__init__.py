"""Infrastructure: C code generation and its cache, vector layouts, components, plug-ins."""
