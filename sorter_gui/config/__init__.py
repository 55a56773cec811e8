"""Configuration: pydantic models over TOML files, validated on load.

Every error names the file, the key and what was expected, e.g.::

    cell.toml: key 'arm.speed_mm_s': Input should be greater than 0 (got -5)

:mod:`~sorter_gui.config.loading` reads and writes any model; the sections are in
:mod:`~sorter_gui.config.devices` (camera, arm), :mod:`~sorter_gui.config.parts` (parts, bins)
and :mod:`~sorter_gui.config.app` (the whole cell). The parts the cell sorts are
``[parts.<name>]`` tables (colour, bin, the classical detector's rule); see docs/catalogue.md.
Without ``[parts]`` the cell's parts are its model's.
"""

from sorter_gui.config.app import (
    AppConfig,
    CalibrationConfig,
    DetectorConfig,
    JobConfig,
    PlannerConfig,
    SimConfig,
    load_app_config,
    resolve_paths,
)
from sorter_gui.config.devices import (
    MAX_IMAGE_SIDE,
    TABLE_CLEARANCE_MM,
    ArmConfig,
    ArmLimitsConfig,
    CameraConfig,
)
from sorter_gui.config.loading import (
    ConfigError,
    StrictModel,
    format_validation_error,
    load_toml,
    parse_model,
    save_toml,
)
from sorter_gui.config.opcua import OpcuaConfig
from sorter_gui.config.parts import (
    COLOUR_EXPECTED,
    REJECT_BIN,
    BinConfig,
    BinRef,
    ClassicRuleConfig,
    PartConfig,
)

__all__ = [
    "COLOUR_EXPECTED",
    "MAX_IMAGE_SIDE",
    "REJECT_BIN",
    "TABLE_CLEARANCE_MM",
    "AppConfig",
    "ArmConfig",
    "ArmLimitsConfig",
    "BinConfig",
    "BinRef",
    "CalibrationConfig",
    "CameraConfig",
    "ClassicRuleConfig",
    "ConfigError",
    "DetectorConfig",
    "JobConfig",
    "OpcuaConfig",
    "PartConfig",
    "PlannerConfig",
    "SimConfig",
    "StrictModel",
    "format_validation_error",
    "load_app_config",
    "load_toml",
    "parse_model",
    "resolve_paths",
    "save_toml",
]
