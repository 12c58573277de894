"""The scene: its immutable model, its typed render settings, the checked
reads of a scene file's sections, the files a scene may read, and the
float64 arrays the renderers share. NumPy only."""
