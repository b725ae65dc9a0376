"""A meshcat window without a server, and the self-contained page it renders.

meshcat's ``Visualizer`` sends every command to a window; ``StaticWindow`` is a window that
keeps the commands in memory (in the scene tree the meshcat server would keep) instead of
starting a ZMQ server subprocess, and renders them as meshcat's own self-contained page
(three.js inlined), which plays offline:

    vis = static_visualizer()
    ...                       # set_object / set_transform / set_animation as usual
    html = vis.static_html()  # one page, no server, no port, nothing left running
"""

from __future__ import annotations

import base64
import warnings
from pathlib import Path
from typing import Any

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated ioloop module
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
from meshcat.servers.tree import SceneTree, find_node, walk

try:  # meshcat vendors umsgpack
    import umsgpack
except ImportError:  # pragma: no cover
    from meshcat import umsgpack  # type: ignore

MESHCAT_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"


class StaticWindow:
    """A meshcat window that keeps the scene in memory and needs no server.

    It stores each command as the meshcat server would (the object, transform, properties
    and animation of every path) and ``get_scene`` renders the page the server's
    ``static_html`` would give."""

    def __init__(self) -> None:
        self.tree = SceneTree()

    def send(self, command: Any) -> None:
        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        kind = data["type"]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ValueError(f"StaticWindow cannot handle a {kind!r} command")

    def get_scene(self) -> str:
        commands = []
        for node in walk(self.tree):
            blobs = ([node.object] if node.object is not None else []) + list(node.properties)
            blobs += [b for b in (node.transform, node.animation) if b is not None]
            commands += [_command_js(b) for b in blobs]
        animations = sum(node.animation is not None for node in walk(self.tree))
        return _PAGE.format(mainminjs=MESHCAT_JS.read_text(), commands="".join(commands), animations=animations)

    def close(self) -> None:  # nothing runs: nothing to stop
        pass


def _command_js(data: bytes) -> str:
    return (
        'fetch("data:application/octet-binary;base64,{}").then(r => r.arrayBuffer())'
        ".then(b => viewer.handle_command_bytearray(new Uint8Array(b)));\n".format(
            base64.b64encode(data).decode("ascii")
        )
    )


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>lesson_lib: ball interception</title></head>
<body>
<div id="meshcat-pane"></div>
<script>
{mainminjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var animations_in_page = {animations};  // how many the commands below load (read by the site's tests)
{commands}
</script>
<style>
body {{margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</body>
</html>
"""


def static_visualizer() -> meshcat.Visualizer:
    """A meshcat Visualizer that starts no server (see ``StaticWindow``)."""
    return meshcat.Visualizer(window=StaticWindow())
