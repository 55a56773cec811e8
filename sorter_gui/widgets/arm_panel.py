"""The arm panel: connection, live pose, alarms, and (once the operator enables control) home,
jog, gripper and speed. It talks to :class:`~sorter_gui.cell.arm_service.ArmService` only."""

from __future__ import annotations

from collections.abc import Callable

from PySide6.QtCore import Slot
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.arm_service import ArmService
from sorter_gui.domain.arm import GripperState, Pose


class ArmPanel(QWidget):
    def __init__(
        self,
        arm: ArmService,
        list_ports: Callable[[], list[str]],
        speed_mm_s: float,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.arm = arm
        self._list_ports = list_ports

        self.port = QComboBox()
        self.port.setEditable(True)
        self.refresh_button = QPushButton("Refresh")
        self.connect_button = QPushButton("Connect")
        self.disconnect_button = QPushButton("Disconnect")
        self.enable = QCheckBox("Enable control (otherwise monitor only)")
        self.pose_label = QLabel("—")
        self.alarm_label = QLabel("none")
        self.clear_button = QPushButton("Clear alarms")
        self.reset_estop_button = QPushButton("Reset E-STOP")
        self.home_button = QPushButton("Home")
        self.step = QDoubleSpinBox(minimum=0.5, maximum=50.0, value=5.0, suffix=" mm/°")
        self.speed = QDoubleSpinBox(minimum=1.0, maximum=500.0, value=speed_mm_s, suffix=" mm/s")
        self.speed_button = QPushButton("Set speed")

        conn = QHBoxLayout()
        conn.addWidget(QLabel("Port"))
        conn.addWidget(self.port, 1)
        conn.addWidget(self.refresh_button)
        conn.addWidget(self.connect_button)
        conn.addWidget(self.disconnect_button)

        status = QFormLayout()
        status.addRow("Pose", self.pose_label)
        status.addRow("Alarms", self.alarm_label)
        alarm_row = QHBoxLayout()
        alarm_row.addWidget(self.clear_button)
        alarm_row.addWidget(self.reset_estop_button)
        status.addRow(alarm_row)

        self.jog_buttons: dict[str, QPushButton] = {}
        jog = QGridLayout()
        for row, axis in enumerate(("x", "y", "z", "r")):
            for col, sign in enumerate((-1, 1)):
                name = f"{axis}{'+' if sign > 0 else '-'}"
                button = QPushButton(name.upper())
                button.clicked.connect(lambda _=False, a=axis, s=sign: self._jog(a, s))
                self.jog_buttons[name] = button
                jog.addWidget(button, row, col)
        jog.addWidget(QLabel("step"), 4, 0)
        jog.addWidget(self.step, 4, 1)

        self.gripper_buttons: dict[GripperState, QPushButton] = {}
        grip = QHBoxLayout()
        for state in GripperState:
            button = QPushButton(f"Gripper {state.value}")
            button.clicked.connect(lambda _=False, s=state: self.arm.set_gripper(s))
            self.gripper_buttons[state] = button
            grip.addWidget(button)

        speed = QHBoxLayout()
        speed.addWidget(self.speed)
        speed.addWidget(self.speed_button)

        control = QGroupBox("Control")
        control_layout = QVBoxLayout(control)
        control_layout.addWidget(self.home_button)
        control_layout.addLayout(jog)
        control_layout.addLayout(grip)
        control_layout.addLayout(speed)
        self.control_box = control

        layout = QVBoxLayout(self)
        layout.addLayout(conn)
        layout.addLayout(status)
        layout.addWidget(self.enable)
        layout.addWidget(control)
        layout.addStretch(1)

        self.refresh_button.clicked.connect(self.refresh_ports)
        self.connect_button.clicked.connect(self._connect)
        self.disconnect_button.clicked.connect(self.arm.disconnect_arm)
        self.enable.toggled.connect(self.arm.set_control_enabled)
        self.clear_button.clicked.connect(self.arm.clear_alarms)
        self.reset_estop_button.clicked.connect(self.arm.reset_estop)
        self.home_button.clicked.connect(self.arm.home)
        self.speed_button.clicked.connect(lambda: self.arm.set_speed(self.speed.value()))
        arm.pose_changed.connect(self.show_pose)
        arm.alarms_changed.connect(self.show_alarms)
        arm.connected_changed.connect(self._update_enabled)
        arm.control_changed.connect(self._update_enabled)
        arm.estop_changed.connect(self._update_enabled)
        self.refresh_ports()
        self._update_enabled()

    @Slot()
    def refresh_ports(self) -> None:
        current = self.port.currentText()
        self.port.clear()
        self.port.addItems(self._list_ports())
        if current:
            self.port.setCurrentText(current)

    def _connect(self) -> None:
        text = self.port.currentText().strip()
        self.arm.connect_arm(text or None)

    def _jog(self, axis: str, sign: int) -> None:
        d = sign * self.step.value()
        deltas = {"x": (d, 0, 0, 0), "y": (0, d, 0, 0), "z": (0, 0, d, 0), "r": (0, 0, 0, d)}
        self.arm.jog(*deltas[axis])

    @Slot(object)
    def show_pose(self, pose: Pose) -> None:
        self.pose_label.setText(
            f"x {pose.x:7.1f}  y {pose.y:7.1f}  z {pose.z:6.1f} mm   r {pose.r:6.1f}°"
        )

    @Slot(object)
    def show_alarms(self, alarms: tuple[int, ...]) -> None:
        self.alarm_label.setText(", ".join(f"0x{a:02x}" for a in alarms) if alarms else "none")
        self.alarm_label.setStyleSheet("color: red;" if alarms else "")

    @Slot()
    def _update_enabled(self, *_: object) -> None:
        connected = self.arm.connected
        usable = connected and self.arm.control_enabled and not self.arm.estopped
        self.control_box.setEnabled(usable)
        self.connect_button.setEnabled(not connected)
        self.disconnect_button.setEnabled(connected)
        self.reset_estop_button.setEnabled(self.arm.estopped)
