"""The car-body FE file (``models/carbody_fe.toml``): geometry, materials, mesh, tuning.

Validated with pydantic (strict, unknown keys rejected); errors name the
file, the key, the value and what is allowed (:func:`saps.params.validate_model`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ...params import load_toml_model, validate_model

#: default car-body FE file shipped with saps
DEFAULT_CARBODY_CONFIG = Path(__file__).resolve().parents[3] / "models" / "carbody_fe.toml"

# ---------------------------------------------------------------- configuration

Len = Annotated[float, Field(gt=0, le=10.0)]
Thick = Annotated[float, Field(gt=0, le=0.5)]
Frac = Annotated[float, Field(ge=0, le=1)]


class _Cfg(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class Material(_Cfg):
    """Equivalent homogeneous material of a part."""

    youngs_modulus: Annotated[float, Field(gt=0, le=5e11)]
    poisson_ratio: Annotated[float, Field(ge=0, lt=0.5)]
    density: Annotated[float, Field(ge=0, le=2e4)]


class Panel(Material):
    thickness: Thick


class Shell(_Cfg):
    width: Annotated[float, Field(gt=1.0, le=4.5)]
    floor_top: Annotated[float, Field(gt=0.3, le=2.5)]
    roof_top: Annotated[float, Field(gt=1.5, le=5.5)]


class EndWalls(Panel):
    gangway_width: Annotated[float, Field(ge=0, le=4.0)]
    gangway_height: Annotated[float, Field(ge=0, le=4.0)]


class Partitions(Panel):
    x_positions: list[float]  # X of the partitions (vestibule walls), full cross-section
    passage_width: Annotated[float, Field(ge=0, le=4.0)]
    passage_height: Annotated[float, Field(ge=0, le=4.0)]


class Windows(_Cfg):
    count: Annotated[int, Field(ge=0, le=60)]
    width: Len
    pitch: Len
    sill_height: Len          # above the floor top
    height: Len


class Doors(_Cfg):
    centres: list[float]      # X of the door centres, both sides
    width: Len
    height: Len               # above the floor top


class SoleBars(Material):
    width: Thick
    height: Thick


class LongitudinalBeams(Material):
    y_positions: list[float]
    width: Thick
    height: Thick


class CrossBeams(Material):
    x_positions: list[float]
    width: Thick
    height: Thick


class RoofRibs(Material):
    x_positions: list[float]
    width: Thick
    height: Thick             # below the roof


class EndBeams(Material):
    width: Thick
    height: Thick


class Bolsters(Material):
    width: Annotated[float, Field(gt=0, le=2.0)]
    height: Thick             # below the floor bottom: the air-spring seat is its bottom face


class Brackets(Material):
    size: Thick               # square section


class Mounts(_Cfg):
    secondary_y: Len
    yaw_y: Len
    converter_x: Len
    converter_y: Len
    patch_radius: Annotated[float, Field(gt=0, le=1.0)]


class NonStructural(_Cfg):
    floor: Frac
    roof: Frac
    side_walls: Frac
    end_walls: Frac
    underframe: Frac

    @model_validator(mode="after")
    def _sum(self):
        s = self.floor + self.roof + self.side_walls + self.end_walls + self.underframe
        if abs(s - 1.0) > 1e-6:
            raise ValueError(f"@nonstructural@{s:g} (sum of the fractions)@the fractions sum to 1")
        return self


class Mesh(_Cfg):
    longitudinal_size: Annotated[float, Field(gt=0)]
    section_size: Annotated[float, Field(gt=0)]


class Tuning(_Cfg):
    stiffness_factor: Annotated[float, Field(gt=0.1, le=10.0)] = 1.0
    match_bending_frequency: bool = False


class CarbodyConfig(_Cfg):
    """Geometry, materials and mesh of the car-body FE model (SI units).

    The length, pivot distance, mount heights and sensor positions come from
    the vehicle file; see ``models/carbody_fe.toml`` for the meaning of every
    key.
    """

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data):
        if isinstance(data, dict) and "converter_box" in data:
            raise ValueError("@converter_box@" + repr(data["converter_box"]) + "@not in the car-body "
                             "FE file: the converter's box size is the vehicle file's "
                             "[converter] size = [length, width, height]")
        return data

    shell: Shell
    floor: Panel
    roof: Panel
    side_walls: Panel
    end_walls: EndWalls
    partitions: Partitions
    windows: Windows
    doors: Doors
    sole_bars: SoleBars
    longitudinal_beams: LongitudinalBeams
    cross_beams: CrossBeams
    roof_ribs: RoofRibs
    end_beams: EndBeams
    bolsters: Bolsters
    brackets: Brackets
    mounts: Mounts
    nonstructural: NonStructural
    mesh: Mesh
    tuning: Tuning = Tuning()
    source: str = "<memory>"
    digest: str = ""

    @model_validator(mode="after")
    def _geometry(self):
        s = self
        hw = s.shell.width / 2
        inner_h = s.shell.roof_top - s.roof.thickness - s.shell.floor_top
        checks = [
            (s.shell.floor_top - s.floor.thickness - s.bolsters.height > 0, "bolsters.height",
             s.bolsters.height, f"< shell.floor_top - floor.thickness = "
             f"{s.shell.floor_top - s.floor.thickness:g} m (the air-spring seat stays above rail)"),
            (inner_h > 1.0, "shell.roof_top", s.shell.roof_top,
             f"> shell.floor_top + roof.thickness + 1 m = "
             f"{s.shell.floor_top + s.roof.thickness + 1.0:g} m (an interior height)"),
            (s.side_walls.thickness < hw / 4, "side_walls.thickness", s.side_walls.thickness,
             f"< shell.width/8 = {hw / 4:g} m"),
            (s.sole_bars.width < hw / 2, "sole_bars.width", s.sole_bars.width,
             f"< shell.width/4 = {hw / 2:g} m"),
            (s.sole_bars.width > s.side_walls.thickness, "sole_bars.width", s.sole_bars.width,
             f"> side_walls.thickness = {s.side_walls.thickness:g} m"),
            (s.sole_bars.height >= s.floor.thickness, "sole_bars.height", s.sole_bars.height,
             f">= floor.thickness = {s.floor.thickness:g} m"),
            (s.sole_bars.height < s.shell.floor_top, "sole_bars.height", s.sole_bars.height,
             f"< shell.floor_top = {s.shell.floor_top:g} m"),
            (s.windows.count == 0 or s.windows.width < s.windows.pitch, "windows.width",
             s.windows.width, f"< windows.pitch = {s.windows.pitch:g} m"),
            (s.windows.count == 0 or s.windows.sill_height + s.windows.height < inner_h,
             "windows.height", s.windows.height,
             f"< {inner_h - s.windows.sill_height:g} m (sill_height + height below the roof)"),
            (not s.doors.centres or s.doors.height < inner_h, "doors.height", s.doors.height,
             f"< {inner_h:g} m (below the roof)"),
            (s.end_walls.gangway_width < s.shell.width - 2 * s.side_walls.thickness,
             "end_walls.gangway_width", s.end_walls.gangway_width,
             f"< {s.shell.width - 2 * s.side_walls.thickness:g} m (inside the side walls)"),
            (s.end_walls.gangway_height < inner_h, "end_walls.gangway_height",
             s.end_walls.gangway_height, f"< {inner_h:g} m (below the roof)"),
            (s.mounts.secondary_y < hw, "mounts.secondary_y", s.mounts.secondary_y,
             f"< shell.width/2 = {hw:g} m"),
            (s.mounts.yaw_y + s.brackets.size / 2 <= hw, "mounts.yaw_y", s.mounts.yaw_y,
             f"<= shell.width/2 - brackets.size/2 = {hw - s.brackets.size / 2:g} m"),
            (s.mounts.converter_y < hw - s.sole_bars.width, "mounts.converter_y",
             s.mounts.converter_y,
             f"< shell.width/2 - sole_bars.width = {hw - s.sole_bars.width:g} m"),
            (s.mesh.section_size <= min(s.shell.width, inner_h) / 4, "mesh.section_size",
             s.mesh.section_size, f"<= min(shell.width, interior height)/4 = "
             f"{min(s.shell.width, inner_h) / 4:g} m (at least 4 elements across the section)"),
        ]
        for y in s.longitudinal_beams.y_positions:
            checks.append((abs(y) + s.longitudinal_beams.width / 2 < hw - s.sole_bars.width,
                           "longitudinal_beams.y_positions", y,
                           f"|y| + width/2 < shell.width/2 - sole_bars.width = "
                           f"{hw - s.sole_bars.width:g} m"))
        checks.append((s.roof_ribs.height < inner_h / 4, "roof_ribs.height", s.roof_ribs.height,
                       f"< interior height/4 = {inner_h / 4:g} m"))
        pa = s.partitions
        checks.append((pa.passage_height < inner_h, "partitions.passage_height",
                       pa.passage_height, f"< {inner_h:g} m (below the roof)"))
        checks.append((pa.passage_width < s.shell.width - 2 * s.side_walls.thickness,
                       "partitions.passage_width", pa.passage_width,
                       f"< {s.shell.width - 2 * s.side_walls.thickness:g} m "
                       "(inside the side walls)"))
        for ok, key, value, allowed in checks:
            if not ok:
                raise ValueError(f"@{key}@{value!r}@{allowed}")
        return self


def carbody_config_from_dict(data: dict, source: str = "<memory>") -> CarbodyConfig:
    """Validate a parsed car-body FE dict; raise :class:`SapsInputError` on any problem
    (the same checks and messages as vehicle files: :func:`saps.params.validate_model`)."""
    return validate_model(CarbodyConfig, data, source)


def load_carbody_config(path: str | Path | None = None) -> CarbodyConfig:
    """Load and validate a car-body FE file (TOML).

    Parameters
    ----------
    path : str or Path, optional
        Default ``models/carbody_fe.toml``.

    Returns
    -------
    CarbodyConfig

    Raises
    ------
    SapsInputError
        Naming the file, the key, the value and what is allowed.
    """
    return load_toml_model(CarbodyConfig,
                           Path(path) if path is not None else DEFAULT_CARBODY_CONFIG,
                           "car-body FE file")
