"""``semgraph learn-ontology``: learn connectivity, shape / size / doorway tables and priors from annotated maps.

Examples::

    semgraph learn-ontology --cold Stockholm --floors 4 5 7 -o cold.yaml
    semgraph learn-ontology --floorplans OFFICE -o floorplans.yaml
    semgraph learn-ontology --cold Stockholm --floors 4 5 7 --categories office -o office-learned.yaml
"""

from __future__ import annotations

import argparse

NAME = "learn-ontology"


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        NAME,
        help="learn ontology tables from annotated maps (COLD, floor plans)",
        description=(
            "Count co-occurrences of neighbouring room categories and of categories with property values "
            "(shape and size from the room outlines, doorway from COLD places), add Laplace smoothing and "
            "normalise (Pronobis & Jensfelt, ICRA 2012). Writes a validated ontology YAML."
        ),
    )
    p.add_argument("--cold", "--train", dest="cold", metavar="BUILDING",
                   help="COLD building to learn from: any building folder of the COLD layout under the data root")
    p.add_argument(
        "--floors", "--train-floors", dest="floors", nargs="+", metavar="N",
        help="COLD ground-truth maps to use (e.g. Stockholm floors 4 5 7, Saarbrucken seq1; default all)",
    )
    p.add_argument("--floorplans", metavar="TYPE", choices=["OFFICE", "SCHOOL", "office", "school"],
                   help="annotated floor plans of this building type")
    p.add_argument(
        "--categories", default="native", metavar="NATIVE|ONTOLOGY",
        help="'native' (default): the datasets' own labels become categories; 'office' (or another bundled "
        "ontology / YAML path): map labels onto its categories and keep its objects and other tables",
    )
    p.add_argument("--alpha", type=float, default=1.0, help="Laplace pseudo-count (default 1)")
    p.add_argument("--properties", nargs="+", default=["shape", "size", "doorway"],
                   choices=["shape", "size", "doorway"], help="properties to learn (default: all three)")
    p.add_argument("--unscored-rooms", choices=["pass-through", "drop"], default="pass-through",
                   help="rooms whose label maps to no category (a printer area, an elevator): passed through, so "
                   "the rooms around one count as adjacent (default), or their adjacencies dropped")
    p.add_argument("--name", default=None, help="name of the learned ontology (default: learned)")
    p.add_argument("-o", "--output", required=True, help="output YAML file")
    p.set_defaults(func=handler)
    return p


def handler(args) -> int:
    from tqdm import tqdm

    from semgraph.cli import CLIError
    from semgraph.ontology import load_ontology, save_ontology
    from semgraph.ontology.learning import (
        COLD_TO_OFFICE,
        FLOORPLAN_TO_OFFICE,
        annotated_map_from_floorplan,
        annotated_maps_from_cold,
        learn_ontology,
    )

    if args.floors and not args.cold:
        raise CLIError("--floors needs --cold BUILDING")
    if not args.cold and not args.floorplans:
        raise CLIError("give --cold BUILDING and/or --floorplans TYPE")
    maps = []
    if args.cold:
        try:
            maps += annotated_maps_from_cold(args.cold, args.floors)
        except ValueError as exc:  # unknown building or map
            raise CLIError(f"--cold {args.cold}: {exc}") from None
    if args.floorplans:
        from semgraph.datasets.floorplans import list_floorplans, load_floorplan

        paths = list_floorplans(args.floorplans)
        for path in tqdm(paths, desc="floor plans", unit="file", disable=len(paths) < 5):
            maps.append(annotated_map_from_floorplan(load_floorplan(path)))
    base = None
    cmap = None
    if args.categories != "native":
        base = load_ontology(args.categories)
        cmap = {}
        if args.cold and base.name == "office":
            from semgraph.ontology.learning import UnmappedCategoryError, cold_category

            cmap.update(COLD_TO_OFFICE)
            try:  # every COLD code is mapped or documented as uncategorised
                for m in maps[: len(maps)]:
                    for rid, r in m.rooms.items():
                        if m.source and "cold" in m.source.lower() or not args.floorplans:
                            cold_category(r.category, f"{m.name} room {rid}")
            except UnmappedCategoryError as exc:
                raise CLIError(str(exc)) from None
        if args.floorplans:
            cmap.update(FLOORPLAN_TO_OFFICE if base.name == "office" else {})
        if not cmap:
            # map dataset labels onto the base ontology through its names and synonyms
            labels = {r.category for m in maps for r in m.rooms.values()}
            names = {lab: m.label_names.get(lab, lab) for m in maps for lab in labels}
            for lab in labels:
                for candidate in (lab, names.get(lab, lab)):
                    try:
                        cats = base.resolve_category(candidate)
                    except KeyError:
                        continue
                    if len(cats) == 1:
                        cmap[lab] = cats[0]
                        break
        if not cmap:
            raise CLIError(f"no dataset label maps onto a category of ontology '{base.name}'")
    onto = learn_ontology(
        maps,
        category_map=cmap,
        properties=args.properties,
        alpha=args.alpha,
        name=args.name or (f"{base.name}-learned" if base else "learned"),
        base=base,
        unscored_rooms=args.unscored_rooms,
    )
    path = save_ontology(onto, args.output)
    n_rooms = sum(onto.provenance["rooms_per_category"].values())
    print(
        f"learned {onto.n_categories} categories from {len(maps)} maps ({n_rooms} rooms, "
        f"{onto.provenance['adjacent_pairs']} adjacent pairs) -> {path}"
    )
    return 0
