"""What a render produces on disk and in a notebook: one module per image
format merged into a registry, the streaming writer, completeness checks,
atomic files, camera metadata, and RenderResult."""
