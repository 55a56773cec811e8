"""The application's configuration: every section, checked against each other (bins in reach,
every part with a bin), and loaded with its relative paths resolved."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from sorter_gui.config.devices import ArmConfig, CameraConfig
from sorter_gui.config.loading import (
    ConfigError,
    DetectorKind,
    StrictModel,
    field_error,
    load_toml,
)
from sorter_gui.config.opcua import OpcuaConfig
from sorter_gui.config.parts import REJECT_BIN, BinConfig, BinRef, PartConfig
from sorter_gui.domain.catalogue import PART_NAME_RULE, is_part_name, part_name_key
from sorter_gui.domain.part_rules import PartRule, default_rule


class DetectorConfig(StrictModel):
    kind: DetectorKind = "diffddet"
    model: Path | None = Field(None, description="DiffDDet checkpoint (unset: the shipped model)")
    steps: int = Field(1, ge=1, le=10)
    score_threshold: float | None = Field(
        None,
        ge=0,
        le=1,
        description="drop detections scoring lower (unset: the model's own operating point, "
        "chosen on its validation split; 0.5 for a model that records none)",
    )
    device: str = "cpu"
    min_map50: float | None = Field(
        None,
        ge=0,
        le=1,
        description="use the classical detector instead when the model's recorded validation "
        "mAP50 (category x direction) is below this",
    )


class PlannerConfig(StrictModel):
    method: Literal["ga", "ga-nn", "best", "nn", "exact"] = "best"
    generations: int = Field(300, ge=1, le=100_000)
    population: int = Field(60, ge=4, le=10_000)
    crossover_probability: float = Field(0.9, ge=0, le=1)
    mutation_probability: float = Field(0.2, ge=0, le=1)
    patience: int = Field(60, ge=1)
    seed: int | None = 0


class CalibrationConfig(StrictModel):
    file: Path | None = None
    homography: list[list[float]] | None = Field(
        None, description="3x3 image pixel -> table mm homography"
    )
    angle_offset_deg: float = 0.0
    fiducials: list[tuple[float, float]] | None = Field(
        None,
        description="printed marks at these table positions [[x_mm, y_mm], ...], in view and "
        "clear of the parts, for the job to check that the camera has not moved (unset: the "
        "simulated table's own marks; none on a real cell)",
    )
    fiducial_radius_mm: float = Field(
        3.0, gt=0, le=50, description="the radius of a fiducial's black quadrants"
    )
    drift_tolerance_px: float = Field(
        1.0,
        gt=0,
        le=50,
        description="a camera whose fiducials are seen further than this from where the "
        "calibration puts them has moved",
    )


class SimConfig(StrictModel):
    seed: int = 0
    parts: int = Field(12, ge=0, le=200)
    angles: Literal["any", "paper"] = Field(
        "any", description="any: parts at any angle, as on a real table; paper: near 0/45/90/135"
    )
    table: Literal["apart", "hostile"] = Field(
        "hostile",
        description="hostile (the default): touching parts, heaps, strangers, drifting light, "
        "jaws that take room (each feature's key below overrides); apart: the kind table, parts "
        "4 mm apart on one mat under one light",
    )
    scene: Path | None = Field(
        None, description="a table saved by python -m sorter_gui.sim table --save-scene"
    )
    touching: bool | None = Field(None, description="half the parts right next to another")
    heaps: int | None = Field(None, ge=0, le=50, description="parts lying partly on another")
    strangers: int | None = Field(
        None, ge=0, le=50, description="screws, nuts, ties, tape, wire, coins: never to be picked"
    )
    background: Literal["mat", "wood", "paper", "foam", "printed", "random"] | None = None
    light_drift: float | None = Field(
        None, ge=0, le=0.5, description="brightness and colour swing over a job (fraction)"
    )
    flicker: float | None = Field(None, ge=0, le=0.3, description="exposure noise per frame")
    glints: bool | None = Field(None, description="specular highlights on metal")
    arm_shadow: bool | None = Field(None, description="the arm's moving shadow")
    bump_px: float | None = Field(
        None, ge=0, le=50, description="the camera is bumped by this many pixels mid-job"
    )
    bump_at_pick: int | None = Field(None, ge=1, le=10_000, description="after so many picks")
    fingers: bool | None = Field(
        None, description="the jaws take room: they push or land on neighbours (arm.jaw_*)"
    )


class JobConfig(StrictModel):
    max_retries: int = Field(2, ge=0, le=10)
    min_angle_confidence: float = Field(
        0.5,
        ge=0,
        le=1,
        description="a part whose angle the detector is less sure of is looked at again "
        "before it is grasped",
    )
    relooks: int = Field(2, ge=0, le=10, description="fresh looks at an uncertain part")
    records: Path | None = Field(
        None, description="SQLite job records (unset: jobs.sqlite in the user's data folder)"
    )
    grasp_tolerance_deg: float = Field(
        10.0,
        ge=0,
        le=45,
        description="a grasp may turn this far off a part's axis to clear its neighbours",
    )
    foreground_check: bool = Field(
        True, description="foreground no detection explains blocks a grasp (a missed thing)"
    )
    singulation_pushes: int = Field(
        12, ge=0, le=100, description="pushes that separate blocked parts, per job"
    )
    look_from: tuple[float, float] | None = Field(
        None,
        description="where the arm waits (x_mm, y_mm, at approach height) while the camera "
        "looks: clear of the view and of the arm's shadow on it (unset: wherever it is)",
    )
    reject_bin: BinRef | None = Field(
        None,
        description="where the parts the job gives up on go (its retries spent): "
        "{x_mm, y_mm[, z_mm]} or the name of a [bins] table; unset: they stay on the table",
    )
    on_drift: Literal["pause", "accept", "stop"] = Field(
        "pause",
        description="the camera moved since calibration: pause for the operator (accept the "
        "shift or recalibrate), accept it at once (the mapping corrected), or stop the job "
        "(sorter-job, with no operator, stops where this says pause)",
    )


class AppConfig(StrictModel):
    camera: CameraConfig = CameraConfig()
    arm: ArmConfig = ArmConfig()
    detector: DetectorConfig = DetectorConfig()
    planner: PlannerConfig = PlannerConfig()
    calibration: CalibrationConfig = CalibrationConfig()
    bins: dict[str, BinConfig] = Field(default_factory=dict)
    sim: SimConfig = SimConfig()
    job: JobConfig = JobConfig()
    opcua: OpcuaConfig = OpcuaConfig()
    parts: dict[str, PartConfig] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _bins_reachable(self) -> AppConfig:
        for name, b in self.bins.items():
            self._check_reach(("bins", name), b)
        self._check_parts()
        self._check_reject()
        return self

    def _check_reach(self, loc: tuple[str, ...], b: BinConfig) -> None:
        found = self.arm.bin_problem(b.x_mm, b.y_mm, b.z_mm)
        if found is not None:
            key, message = found
            if key is None:
                raise field_error(loc, message, b.model_dump())
            raise field_error((*loc, key), message, getattr(b, key))

    def _check_parts(self) -> None:
        seen: dict[str, str] = {}
        for name, part in self.parts.items():
            if not is_part_name(name):
                raise field_error(("parts", name), PART_NAME_RULE, name)
            key = part_name_key(name)
            if key in seen:
                raise field_error(
                    ("parts", name),
                    f"names the same part as parts.{seen[key]} (part names must "
                    "differ by more than case)",
                    name,
                )
            seen[key] = name
            if isinstance(part.bin, BinConfig):
                self._check_reach(("parts", name, "bin"), part.bin)
            elif isinstance(part.bin, str) and part.bin not in self.bins:
                raise field_error(
                    ("parts", name, "bin"),
                    f"no [bins.{part.bin}] table (bins: {', '.join(self.bins) or 'none'})",
                    part.bin,
                )
            elif part.bin is None and name not in self.bins:
                raise field_error(
                    ("parts", name, "bin"),
                    "the part has no bin: expected bin = {x_mm, y_mm[, z_mm]}, the name of a "
                    f"[bins] table, or a [bins.{name}] table",
                    None,
                )
        fallbacks = [n for n in self.parts if (r := self.classic_rule(n)) and r.is_fallback]
        if len(fallbacks) > 1:
            raise field_error(
                ("parts", fallbacks[-1], "classic"),
                f"the classical detector's rules of {', '.join(fallbacks)} have no condition "
                "(each would take every region no other rule claims); expected at most one: "
                "give the others a hue or width condition",
                None,
            )
        if self.parts:
            used = {self.bin_of(n)[0] for n in self.parts} | {
                r[0] for r in [self.reject()] if r is not None
            }
            for name in self.bins:
                if name not in used:
                    raise field_error(
                        ("bins", name),
                        f"no part uses this bin (parts: {', '.join(self.parts)}); expected "
                        f'bin = "{name}" in a [parts] table, or job.reject_bin = "{name}"',
                        None,
                    )

    def _check_reject(self) -> None:
        ref = self.job.reject_bin
        if ref is None:
            return
        if isinstance(ref, str):
            if ref not in self.bins:
                raise field_error(
                    ("job", "reject_bin"),
                    f"no [bins.{ref}] table (bins: {', '.join(self.bins) or 'none'})",
                    ref,
                )
        else:
            self._check_reach(("job", "reject_bin"), ref)
        name, where = self.reject()  # type: ignore[misc]
        for part in self.parts:
            bin_name, b = self.bin_of(part)  # type: ignore[misc]
            if (bin_name == name and isinstance(ref, str)) or b.point == where.point:
                raise field_error(
                    ("job", "reject_bin"),
                    f"is also the bin of part {part}; expected a bin of its own",
                    ref if isinstance(ref, str) else ref.model_dump(),
                )

    # --- the parts, resolved --------------------------------------------------------

    @property
    def part_names(self) -> tuple[str, ...] | None:
        """The ``[parts]`` names in file order, or None without ``[parts]``."""
        return tuple(self.parts) or None

    def bin_of(self, part: str) -> tuple[str, BinConfig] | None:
        """(bin name, bin) of a part: its ``[parts]`` bin (given in place: named after the
        part), else the ``[bins]`` table of its name, else None."""
        spec = self.parts.get(part)
        ref = None if spec is None else spec.bin
        if isinstance(ref, BinConfig):
            return part, ref
        name = ref if isinstance(ref, str) else part
        found = self.bins.get(name)
        return None if found is None else (name, found)

    def reject(self) -> tuple[str, BinConfig] | None:
        """(bin name, bin) of ``job.reject_bin``, or None."""
        ref = self.job.reject_bin
        if ref is None:
            return None
        if isinstance(ref, BinConfig):
            return REJECT_BIN, ref
        found = self.bins.get(ref)
        return None if found is None else (ref, found)

    def classic_rule(self, part: str) -> PartRule | None:
        """The classical detector's rule for a part: its ``[parts.<name>.classic]``, else the
        paper's default for one of the paper's parts, else None."""
        spec = self.parts.get(part)
        if spec is not None and spec.classic is not None:
            return spec.classic.rule(part)
        return default_rule(part)


def load_app_config(path: str | Path) -> AppConfig:
    """Load the application config; relative paths inside it are resolved against its folder.
    An empty file (nothing but comments) is refused: it would silently mean every default."""
    config = load_toml(path, AppConfig)
    if not config.model_fields_set:
        raise ConfigError(
            f"{Path(path)}: the configuration file is empty; expected at least one table such "
            "as [camera] or [arm] (the shipped example: resources/config/sim_cell.toml)"
        )
    return resolve_paths(config, Path(path).resolve().parent)


def resolve_paths(config: AppConfig, base: Path) -> AppConfig:
    def fix(p: Path | None) -> Path | None:
        return p if p is None or p.is_absolute() else base / p

    return config.model_copy(
        update={
            "camera": config.camera.model_copy(
                update={
                    "folder": fix(config.camera.folder),
                    "basler_settings": fix(config.camera.basler_settings),
                }
            ),
            "detector": config.detector.model_copy(update={"model": fix(config.detector.model)}),
            "calibration": config.calibration.model_copy(
                update={"file": fix(config.calibration.file)}
            ),
            "job": config.job.model_copy(update={"records": fix(config.job.records)}),
            "sim": config.sim.model_copy(update={"scene": fix(config.sim.scene)}),
            "opcua": config.opcua.model_copy(
                update={
                    "users": fix(config.opcua.users),
                    "recipes": fix(config.opcua.recipes),
                    "pki": fix(config.opcua.pki),
                }
            ),
        }
    )
