"""Plots of instances and plans (matplotlib), in the style of the paper's Figures 1 and 3.

Every function draws on ``ax`` (a new figure's axes when None) and returns the
axes; :func:`save` writes any axes' figure to a PNG.  No pyplot state is used,
so the functions are safe in scripts, tests and servers.
"""

from __future__ import annotations

import numpy as np
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from .route import Kind

__all__ = ["plot_instance", "plot_plan", "draw_relocation", "save", "to_svg", "plan_html"]

POI_STYLE = dict(marker="s", s=9, color="#c0392b", zorder=3, label="POI")
STATION_STYLE = dict(marker="x", s=22, color="#555555", linewidths=1.0, zorder=2,
                     label="charging station")
START_STYLE = dict(marker="*", s=160, color="#f1c40f", edgecolors="black", zorder=6,
                   label="start s")


def _axes(ax, size=(9.5, 7.5)):
    if ax is None:
        fig = Figure(figsize=size, layout="constrained")
        ax = fig.subplots()
    return ax


def _legend(ax):
    ax.set_xlabel("x (instance units)")
    ax.set_ylabel("y (instance units)")
    handles, labels = ax.get_legend_handles_labels()
    first = {}
    for h, lab in zip(handles, labels, strict=True):
        first.setdefault(lab, h)  # layers drawn twice (a relocation overlay) appear once
    ax.legend(list(first.values()), list(first), loc="upper left", bbox_to_anchor=(1.01, 1.0),
              fontsize=8, frameon=False)


def _zones(ax, inst):
    """The no-fly zones of ``inst`` (buffered, as travel avoids them), hatched red."""
    zones = getattr(inst, "zones", None)
    if zones is None:
        return
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path
    from shapely.geometry.polygon import orient

    for t, poly in enumerate(zones.buffered):
        rings = [np.asarray(r.coords) for r in (orient(poly).exterior, *orient(poly).interiors)]
        verts = np.vstack(rings)
        codes = np.concatenate([[Path.MOVETO] + [Path.LINETO] * (len(r) - 2) + [Path.CLOSEPOLY]
                                for r in rings])
        ax.add_patch(PathPatch(Path(verts, codes), facecolor="#e74c3c", alpha=0.25,
                               edgecolor="#c0392b", hatch="//", linewidth=0.8, zorder=0,
                               label=f"no-fly zone ({len(zones)})" if t == 0 else None))
    if zones.buffer > 0:  # the zones as given, inside their margin
        for poly in zones.polygons:
            ax.plot(*np.asarray(poly.exterior.coords).T, color="#922b21", linewidth=0.8,
                    zorder=0)


def _disks(ax, centres, radius, **kw):
    radii = np.broadcast_to(np.asarray(radius, dtype=float), (len(centres),))
    patches = [Circle((x, y), r) for (x, y), r in zip(np.asarray(centres), radii, strict=True)]
    style = dict(facecolor="#95a5a6", edgecolor="#7f8c8d", alpha=0.25, linewidth=0.5, zorder=1)
    style.update(kw)
    ax.add_collection(PatchCollection(patches, **style))


def plot_instance(inst, cover=None, ax=None, *, title: str | None = None,
                  show_start: bool = True):
    """Draw POIs, charging stations, the start and (optionally) a cover's disks.

    Parameters
    ----------
    inst
        The :class:`~tourplan.instance.Instance`.
    cover
        A :class:`~tourplan.results.CoverResult` whose disks and centres to draw.
    ax
        Matplotlib axes to draw on (default: a new figure).
    show_start
        Draw the start ``s`` (off for bare point sets, which have none).
    """
    ax = _axes(ax)
    _zones(ax, inst)
    if cover is not None:
        _service_disks(ax, inst, cover.centres)
        ax.scatter(*np.asarray(cover.centres).T, s=6, color="#2c3e50", zorder=4,
                   label=f"service location ({len(cover.centres)})")
    ax.scatter(*inst.pois.T, **{**POI_STYLE, "label": f"POI ({inst.n})"})
    if inst.k:
        ax.scatter(*inst.stations.T, **{**STATION_STYLE, "label": f"station ({inst.k})"})
    if show_start:
        ax.scatter(*inst.start, **START_STYLE)
    ax.set_aspect("equal")
    ax.set_title(title if title is not None else (inst.name or "instance"))
    _legend(ax)
    return ax


def plot_plan(plan, ax=None, *, disks: bool = True, title: str | None = None,
              regions: bool = False, flights: bool | None = None):
    """Draw a plan's route over its instance.

    Legs that go straight from one tour location to the next are solid blue;
    legs routed through charging stations are dashed orange, and the stations
    they use are ringed.  With ``flights`` (default: unless the plan's model
    limits each straight segment, whose flights are its segments) the route is coloured by
    flight instead (one colour per stretch between
    two charges, see :meth:`Plan.flights`).  For a relocated plan the cover's
    original centres are drawn hollow, joined to where they moved, and with
    ``regions`` each location's coverage region is shaded.
    """
    ax = _axes(ax)
    inst = plan.instance
    _zones(ax, inst)
    if plan.relocate is not None and plan.cover is not None:
        draw_relocation(ax, inst, plan.cover.centres, plan.locations, plan.assignment,
                        regions=regions)
        disks = False
    if disks:
        _service_disks(ax, inst, plan.locations)
    ax.scatter(*inst.pois.T, **{**POI_STYLE, "s": 5})
    if inst.k:
        ax.scatter(*inst.stations.T, **{**STATION_STYLE, "s": 14})
    route = plan.route
    pts = route.points
    is_tour = ~(route.mask(Kind.STATION) | route.mask(Kind.VIA))  # bends are inside legs
    # split the route into legs: from one tour waypoint to the next
    stops = np.flatnonzero(is_tour)
    direct, charged = [], []
    for a, b in zip(stops[:-1], stops[1:], strict=True):
        segs = [(pts[t], pts[t + 1]) for t in range(a, b)]
        (charged if b - a > 1 else direct).extend(segs)
    if flights is None:
        flights = not plan.model.per_segment  # flights of a per-segment model are its segments
    if flights:
        import matplotlib as mpl

        cmap = mpl.colormaps["tab10"]
        for t, f in enumerate(plan.flights()):
            fp = f.waypoints.points
            ax.add_collection(LineCollection(list(zip(fp[:-1], fp[1:], strict=True)),
                                             colors=[cmap(t % 10)], linewidths=1.3, zorder=4,
                                             label="flights between charges" if t == 0
                                             else None))
        direct, charged = [], []
    else:
        ax.add_collection(LineCollection(direct, colors="#2471a3", linewidths=1.1, zorder=4,
                                         label="direct leg"))
    if charged:
        ax.add_collection(LineCollection(charged, colors="#e67e22", linewidths=1.4,
                                         linestyles="--", zorder=5, label="leg via stations"))
        used = pts[route.mask(Kind.STATION)]
        ax.scatter(*used.T, s=50, facecolors="none", edgecolors="#e67e22", linewidths=1.2,
                   zorder=5, label=f"station stop ({len(used)})")
    if flights:
        used = pts[route.mask(Kind.STATION)]
        ax.scatter(*used.T, s=50, facecolors="none", edgecolors="#e67e22", linewidths=1.2,
                   zorder=5, label=f"charging stop ({len(used)})")
    ax.scatter(*plan.locations.T, s=8, color="#1b2631", zorder=5, label="service location")
    ax.scatter(*inst.start, **START_STYLE)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(title if title is not None else
                 f"{inst.name or 'plan'}\n{len(plan.locations)} locations, length "
                 f"{plan.length:.1f} ({plan.model.name} model)", fontsize=10)
    _legend(ax)
    return ax


def save(ax, path, dpi: int = 130):
    """Write the figure holding ``ax`` to ``path`` (PNG); returns the path."""
    ax.figure.savefig(path, dpi=dpi)
    return path


def _service_disks(ax, inst, locations) -> None:
    """The disks of radius ``r`` about the service locations; with per-POI radii, which give
    a location no one radius, the disk of radius ``r_i`` about each POI (where it is seen
    from) instead."""
    if inst.uniform_radius:
        _disks(ax, locations, inst.radius)
    else:
        _disks(ax, inst.pois, inst.radii, alpha=0.12)


def _region_polygon(centre, pois, radius, angles=96):
    """The boundary of the intersection of radius-``radius`` disks around ``pois``
    (one radius, or one per POI).

    The region is convex and contains ``centre``, so it is star-shaped from it:
    along each direction ``u`` the boundary is at the smallest ``rho`` with
    ``|centre + rho u - p| = radius`` over the POIs ``p``.
    """
    t = np.linspace(0.0, 2 * np.pi, angles, endpoint=False)
    u = np.column_stack([np.cos(t), np.sin(t)])
    if len(pois) == 0:
        return None
    w = centre - pois  # (k, 2)
    b = u @ w.T  # (angles, k)
    c = np.sum(w * w, axis=1) - radius**2
    rho = (-b + np.sqrt(np.maximum(b * b - c, 0.0))).min(axis=1)
    return centre + np.maximum(rho, 0.0)[:, None] * u


def draw_relocation(ax, inst, before, after, assignment, *, regions: bool = True,
                    order=None, title: str | None = None):
    """Draw service locations before and after relocation, and their coverage regions.

    Parameters
    ----------
    ax
        Matplotlib axes (a new figure's when None).
    inst
        The instance.
    before
        ``(m0, 2)`` locations before relocation (hollow markers).
    after
        ``(m, 2)`` moved locations (filled), e.g. ``Relocation.locations``.
    assignment
        ``(n,)`` index into ``after`` of the location serving each POI.
    regions
        Shade each moved location's region: the intersection of the radius-r
        disks around its POIs, where it may sit and still serve them.
    order
        Optional closed order over ``0..m`` (0 the start) to draw the tour
        through ``after``.

    When ``before`` and ``after`` have the same length, a thin line joins each
    location to where it moved.
    """
    from matplotlib.patches import Polygon

    ax = _axes(ax)
    before = np.asarray(before, dtype=float).reshape(-1, 2)
    after = np.asarray(after, dtype=float).reshape(-1, 2)
    assignment = np.asarray(assignment)
    if regions:
        polys = []
        for i, x in enumerate(after):
            poly = _region_polygon(x, inst.pois[assignment == i], inst.radii[assignment == i])
            if poly is not None:
                polys.append(Polygon(poly, closed=True))
        ax.add_collection(PatchCollection(polys, facecolor="#aed6f1", edgecolor="#5dade2",
                                          alpha=0.5, linewidth=0.5, zorder=1,
                                          label="coverage region"))
    ax.scatter(*inst.pois.T, **{**POI_STYLE, "s": 5})
    if inst.k:
        ax.scatter(*inst.stations.T, **{**STATION_STYLE, "s": 14})
    if order is not None:
        pts = np.vstack([inst.start, after])[np.asarray(order)]
        ax.plot(*pts.T, color="#2471a3", linewidth=1.0, zorder=3, label="tour")
    if len(before) == len(after):
        ax.add_collection(LineCollection(list(zip(before, after, strict=True)),
                                         colors="#7f8c8d", linewidths=0.8, zorder=4,
                                         label="move"))
    ax.scatter(*before.T, s=14, facecolors="none", edgecolors="#7f8c8d", linewidths=0.8,
               zorder=4, label=f"before ({len(before)})")
    ax.scatter(*after.T, s=10, color="#1b2631", zorder=5, label=f"after ({len(after)})")
    ax.scatter(*inst.start, **START_STYLE)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_title(title if title is not None else f"{inst.name or 'relocation'}", fontsize=10)
    _legend(ax)
    return ax


def to_svg(ax) -> str:
    """The figure of ``ax`` as an SVG document (a string), for inline HTML."""
    import io

    buf = io.StringIO()
    ax.figure.savefig(buf, format="svg", bbox_inches="tight")
    text = buf.getvalue()
    return text[text.index("<svg"):]  # without the XML prolog, to embed in HTML


def _table(header, rows) -> str:
    from html import escape

    head = "".join(f"<th>{escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{escape(str(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def plan_html(plan, *, plot: bool = True) -> str:
    """HTML for a notebook: the plan's summary table, its flights and its plot (inline SVG)."""
    from html import escape

    header = ("stage", "method", "result", "status", "bound", "gap", "time (s)")
    title = escape(repr(plan))
    parts = [f"<div><p><b>{title}</b></p>", _table(header, plan.summary_rows())]
    tail = plan.summary().split("\n")[-1]
    if "flight(s)" in tail:
        parts.append(f"<p>{escape(tail)}</p>")
    if plot:
        ax = plot_plan(plan)
        parts.append(to_svg(ax))
    parts.append("</div>")
    return "".join(parts)
