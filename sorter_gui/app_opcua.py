"""``sorter-gui --opcua``: the window's cell served over OPC UA, with the Local / Remote switch
in the status bar."""

from __future__ import annotations

from sorter_gui.cell.opcua_server import OpcuaServer
from sorter_gui.cell.remote_gui import GuiCell
from sorter_gui.cell.services import CellServices
from sorter_gui.widgets.main_window import MainWindow
from sorter_gui.widgets.remote_toggle import RemoteToggle


def serve_window(window: MainWindow, services: CellServices) -> OpcuaServer:
    """Start the server (:class:`~sorter_gui.cell.opcua_server.OpcuaError` when it cannot)."""
    config = services.parts.config.opcua
    cell = GuiCell(services, config.recipes)
    server = OpcuaServer(config, cell)
    server.start()
    window.remote_toggle = RemoteToggle(cell.tracker, config.endpoint)
    window.statusBar().addPermanentWidget(window.remote_toggle)
    return server
