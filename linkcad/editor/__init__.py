"""The graph editor (paper 4.3): a model the tests drive and a browser view (viser).

- :mod:`~linkcad.editor.model`: :class:`GraphEditor`: edits, undo, suggestions.
- :mod:`~linkcad.editor.rules`: what an edit may not do.
- :mod:`~linkcad.editor.preview`: the live linkage and the suggestions it ranks.
- :mod:`~linkcad.editor.app`: the viser page (``pip install 'linkcad[editor]'``).
"""
