"""Build the bundled ontologies (``semgraph/data/ontology/office.yaml``, ``semgraph/data/ontology/home.yaml``) from their sources, so
that every number is traceable.

(Length: one importer of one source format -- the CogX default-knowledge and OMICS tables -- with the
provenance of every number written next to it; splitting it would scatter that trail.)

Sources (``<data>/cogx``, see ``../shared/data/README.md``):

* ``default_knowledge-semmap.xml`` -- the CogX/Dora conceptual map's default knowledge (11 categories):
  room-category connectivity potentials and default, shape / size / appearance given category and defaults,
  default object-existence probability, object observation models (true-positive / true-negative rates).
* ``omics-locations-coocmatrix-subset1.nt`` -- OMICS object ``in`` room pairs, all with probability 0.7.
* ``objloc-defaults-subset1.nt`` -- OMICS-bootstrapped object-in-room scores for 83 objects x 14 rooms.
* ``dora_omics_thingloc.nt`` -- OMICS ``typicalObjectInRoom`` pairs (no numbers).
* COLD-Stockholm ground truth (``<data>/cold``) for the category priors and the doorway table, learned with
  :mod:`semgraph.ontology.learning` on the paper's training floors 4, 5 and 7.

Run ``python -m semgraph.ontology.cogx_import [OUT_DIR]`` (default: the bundled ``ontology/`` folder).
"""

from __future__ import annotations

import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from semgraph.config import ontology_dir, require_data
from semgraph.datasets import DatasetFormatError
from semgraph.ontology.learning import COLD_TO_OFFICE, annotated_maps_from_cold, learn_ontology
from semgraph.ontology.loader import ontology_from_dict, save_ontology
from semgraph.ontology.schema import Ontology

__all__ = [
    "COGX_TO_OFFICE",
    "OFFICE_CATEGORIES",
    "build_home_ontology",
    "build_office_ontology",
    "parse_nt",
    "parse_semmap_xml",
    "write_bundled_ontologies",
]

#: CogX category names -> office.yaml category names.
COGX_TO_OFFICE = {
    "anteroom": "anteroom",
    "bathroom": "bathroom",
    "computerlab": "computer_lab",
    "robotlab": "robot_lab",
    "conferencehall": "conference_hall",
    "hallway": "hallway",
    "kitchen": "kitchen",
    "meetingroom": "meeting_room",
    "doubleoffice": "double_office",
    "singleoffice": "single_office",
    "professorsoffice": "professors_office",
}
#: office.yaml category order: the order the paper lists them in (Sec. VII-A).
OFFICE_CATEGORIES = list(COGX_TO_OFFICE.values())
#: CogX appearance values -> office.yaml appearance values.
COGX_APPEARANCE = {
    "anteroom": "anteroom",
    "bathroom": "bathroom",
    "hallway": "hallway",
    "kitchen": "kitchen",
    "lab": "lab",
    "meetingroom": "meeting_room",
    "office": "office",
}

SEMMAP_XML = "default_knowledge-semmap.xml"
COOC_NT = "omics-locations-coocmatrix-subset1.nt"
OBJLOC_NT = "objloc-defaults-subset1.nt"
THINGLOC_NT = "dora_omics_thingloc.nt"

_COMMITS = {
    SEMMAP_XML: "885e142483095466cbeed981af265f378a4ce112",
    OBJLOC_NT: "3201e397b0910557d6d4ae9698cda0038ccdb0ee",
    THINGLOC_NT: "998b10cbb254cccb811db12a4f78b8c1fa386040",
    COOC_NT: "8bae89839b2208df6cd53f27313f15118176bf55",
}


def _cogx_dir(data_root: str | Path | None) -> Path:
    if data_root is not None:
        return Path(data_root) / "cogx"

    return require_data("cogx")


# --------------------------------------------------------------------------------------------------
# parsers


def parse_semmap_xml(path: str | Path) -> dict:
    """Parse ``default_knowledge-semmap.xml`` into plain tables (CogX names, numbers as in the file).

    Returns ``{"categories": [...file order...], "connectivity": {(a, b): v}, "connectivity_default": v,
    "object_existence_default": p, "shape"|"size"|"appearance": {category: {value: p}},
    "defaults": {prop: {value: p}}, "object_models": {obj: (tp, tn)} (relation ``in-room`` only),
    "default_detector": (tp, tn)}``.
    """

    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise DatasetFormatError(f"invalid XML: {exc}", path, exc.position[0]) from None

    def num(el, attr):
        try:
            return float(el.get(attr))
        except (TypeError, ValueError):
            raise DatasetFormatError(f"<{el.tag}> attribute {attr}={el.get(attr)!r} is not a number", path) from None

    out: dict = {"categories": [], "connectivity": {}, "defaults": {}, "object_models": {}}
    el = root.find("default_room_category_connectivity_potential")
    if el is None:
        raise DatasetFormatError("missing <default_room_category_connectivity_potential>", path)
    out["connectivity_default"] = float(el.text)
    for it in root.findall("room_category_connectivity/item"):
        out["connectivity"][(it.get("room_category1"), it.get("room_category2"))] = num(it, "potential")
    el = root.find("default_object_existence_probability")
    out["object_existence_default"] = float(el.text) if el is not None else None
    for prop in ("shape", "size", "appearance"):
        table: dict[str, dict[str, float]] = {}
        for it in root.findall(f"{prop}_property_given_room_category/item"):
            c = it.get("room_category1")
            if c not in out["categories"]:
                out["categories"].append(c)
            table.setdefault(c, {})[it.get(f"{prop}_property")] = num(it, "probability")
        out[prop] = table
        out["defaults"][prop] = {
            it.get(f"{prop}_property"): num(it, "probability")
            for it in root.findall(f"default_{prop}_property_given_room_category/item")
        }
    for it in root.findall("object_observation_models/item"):
        if it.get("relation") == "in-room":
            out["object_models"][it.get("object_category")] = (
                num(it, "true_positive_probability"),
                num(it, "true_negative_probability"),
            )
    el = root.find("default_object_observation_model")
    out["default_detector"] = (num(el, "true_positive_probability"), num(el, "true_negative_probability"))
    return out


_NT_RE = re.compile(r'^<[^#>]*#([^>]*)>\s+<[^#>]*#([^>]*)>\s+<[^#>]*#([^>]*)>\s*(?:"([^"]*)"(?:\^\^<[^>]*>)?)?\s*\.?\s*$')


def parse_nt(path: str | Path) -> list[tuple[str, str, str, float | None]]:
    """``(subject, predicate, object, value)`` per line of a CogX ``.nt`` file (local names after ``#``;
    value ``None`` when the triple has no literal).  Malformed lines raise with file and line."""

    path = Path(path)
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        m = _NT_RE.match(line.strip())
        if not m:
            raise DatasetFormatError("not an N-Triples statement", path, lineno)
        val = float(m.group(4)) if m.group(4) is not None else None
        out.append((m.group(1), m.group(2), m.group(3), val))
    return out


# --------------------------------------------------------------------------------------------------
# office.yaml


def _cold_tables(data_root: str | Path | None):
    """Priors and doorway table learned from COLD-Stockholm floors 4, 5, 7 (paper's training floors)."""
    import os


    old = os.environ.get("SEMGRAPH_DATA")
    try:
        if data_root is not None:
            os.environ["SEMGRAPH_DATA"] = str(data_root)
        maps = annotated_maps_from_cold("Stockholm", [4, 5, 7])
    finally:
        if data_root is not None:
            if old is None:
                os.environ.pop("SEMGRAPH_DATA", None)
            else:
                os.environ["SEMGRAPH_DATA"] = old
    learned = learn_ontology(maps, COLD_TO_OFFICE, OFFICE_CATEGORIES, properties=("doorway",), name="cold-office")
    return learned


def build_office_ontology(data_root: str | Path | None = None) -> Ontology:
    """The office ontology of the ICRA 2012 paper from the CogX default knowledge (+ OMICS, + COLD priors)."""

    cdir = _cogx_dir(data_root)
    xml = parse_semmap_xml(cdir / SEMMAP_XML)
    if sorted(xml["categories"]) != sorted(COGX_TO_OFFICE):
        raise ValueError(f"{SEMMAP_XML}: expected the 11 categories {sorted(COGX_TO_OFFICE)}, got {xml['categories']}")
    learned = _cold_tables(data_root)

    labels = {
        "computer_lab": "computer lab",
        "robot_lab": "robot lab",
        "conference_hall": "conference hall",
        "meeting_room": "meeting room",
        "double_office": "double office",
        "single_office": "single office",
        "professors_office": "professor's office",
    }
    synonyms = {
        "anteroom": ["antechamber", "vestibule", "ante room"],
        "bathroom": ["toilet", "restroom", "washroom", "lavatory", "wc", "loo"],
        "computer_lab": ["computer room", "terminal room", "computerlab"],
        "robot_lab": ["robotics lab", "robot laboratory", "robotlab"],
        "conference_hall": ["auditorium", "lecture hall", "conferencehall"],
        "hallway": ["corridor", "hall", "passage", "passageway"],
        "kitchen": ["kitchenette", "tea kitchen", "coffee room", "pantry"],
        "meeting_room": ["conference room", "seminar room", "meetingroom"],
        "double_office": ["two-person office", "shared office", "doubleoffice"],
        "single_office": ["one-person office", "singleoffice"],
        "professors_office": ["professor office", "professorsoffice"],
    }
    is_a = {
        "computer_lab": ["lab"],
        "robot_lab": ["lab"],
        "conference_hall": ["meeting_space"],
        "meeting_room": ["meeting_space"],
        "double_office": ["office"],
        "single_office": ["office"],
        "professors_office": ["office"],
    }
    priors = {c: learned.categories[c].prior for c in OFFICE_CATEGORIES}
    categories = {}
    for c in OFFICE_CATEGORIES:
        e: dict = {}
        if c in labels:
            e["label"] = labels[c]
        e["is_a"] = is_a.get(c, ["room"])
        e["synonyms"] = synonyms[c]
        e["prior"] = priors[c]
        categories[c] = e
    abstract = {
        "room": {"description": "any room (root of the taxonomy)", "synonyms": ["space", "area"]},
        "office": {"is_a": ["room"], "synonyms": ["study", "workroom"], "description": "office-like appearance"},
        "lab": {"is_a": ["room"], "synonyms": ["laboratory"], "description": "lab-like appearance"},
        "meeting_space": {"is_a": ["room"], "label": "meeting space", "description": "meeting-room-like appearance"},
    }

    def table(prop, value_map=None):
        vm = value_map or {}
        rows = {}
        for cx, c in COGX_TO_OFFICE.items():
            rows[c] = {vm.get(v, v): p for v, p in xml[prop][cx].items()}
        default = {vm.get(v, v): p for v, p in xml["defaults"][prop].items()}
        values = list(default)
        rows = {c: {v: r[v] for v in values} for c, r in rows.items()}
        return values, default, rows

    props = {}
    for prop, vm, desc in (
        ("shape", None, "room shape from the length ratio of a rectangle fitted to the outline"),
        ("size", None, "room size from the longest edge of a rectangle fitted to the outline"),
        ("appearance", COGX_APPEARANCE, "general visual appearance (office-like, lab-like, ...)"),
    ):
        values, default, rows = table(prop, vm)
        props[prop] = {"description": desc, "values": values, "default": default, "given_category": rows}
    door = learned.properties["doorway"]
    props["doorway"] = {
        "description": "whether a place of the room is a doorway place (COLD-Stockholm floors 4, 5, 7)",
        "values": list(door.values),
        "default": dict(door.default),
        "given_category": {c: dict(r) for c, r in door.given_category.items()},
    }

    # connectivity: each unordered pair once, in category order
    conn: dict[str, dict[str, float]] = {}
    pos = {c: i for i, c in enumerate(OFFICE_CATEGORIES)}
    for (ax, bx), v in xml["connectivity"].items():
        a, b = sorted((COGX_TO_OFFICE[ax], COGX_TO_OFFICE[bx]), key=pos.__getitem__)
        conn.setdefault(a, {})[b] = v

    # objects
    cooc = {(s, o): v for s, _p, o, v in parse_nt(cdir / COOC_NT)}
    objloc = {(s, o): v for s, _p, o, v in parse_nt(cdir / OBJLOC_NT)}
    thingloc = {(s, o) for s, _p, o, _v in parse_nt(cdir / THINGLOC_NT)}
    # objloc / cooc room names -> office categories (the abstract 'office' covers the three office kinds)
    omics_rooms = {
        "kitchen": "kitchen",
        "bathroom": "bathroom",
        "computer_lab": "computer_lab",
        "hallway": "hallway",
        "office": "office",
        "lecture_hall": "conference_hall",
    }
    cereal = {}
    for room, cat in omics_rooms.items():
        if ("cereal_box", room) in cooc:
            cereal[cat] = {"p": cooc[("cereal_box", room)]}
        elif ("cereal_box", room) in objloc:
            cereal[cat] = {"p": objloc[("cereal_box", room)]}
    if ("Stapler", "Office") not in thingloc or ("Cereal_box", "Kitchen") not in thingloc:
        raise ValueError(f"{THINGLOC_NT}: expected the OMICS pairs Stapler-Office and Cereal_box-Kitchen")
    typical = max(cooc.values())  # 0.7: the value OMICS co-occurrence pairs get in CogX
    default_p = xml["object_existence_default"]
    tp, tn = xml["default_detector"]
    objects = {
        "book": {
            "synonyms": ["books", "binder", "notebook"],
            "default": {"p": default_p},
            "given_category": {
                "office": {"p": 0.8},
                "professors_office": {"lambda": 3.0},
                "meeting_room": {"p": 0.3},
                "conference_hall": {"p": 0.2},
                "computer_lab": {"p": 0.3},
                "robot_lab": {"p": 0.3},
            },
            "detector": {"true_positive": xml["object_models"]["book"][0], "true_negative": xml["object_models"]["book"][1]},
        },
        "cereal_box": {
            "label": "cereal box",
            "synonyms": ["cereal", "cornflakes"],
            "default": {"p": default_p},
            "given_category": cereal,
        },
        "computer": {
            "synonyms": ["pc", "desktop", "laptop", "workstation", "monitor"],
            "default": {"p": default_p},
            "given_category": {
                "single_office": {"lambda": 1.0},
                "double_office": {"lambda": 2.0},
                "professors_office": {"lambda": 1.0},
                "computer_lab": {"lambda": 6.0},
                "robot_lab": {"lambda": 2.0},
                "meeting_room": {"p": 0.3},
                "conference_hall": {"p": 0.5},
                "kitchen": {"p": 0.02},
                "bathroom": {"p": 0.01},
                "hallway": {"p": 0.02},
                "anteroom": {"p": 0.05},
            },
        },
        "robot": {
            "synonyms": ["mobile robot", "robot arm", "manipulator"],
            "default": {"p": 0.01},
            "given_category": {
                "robot_lab": {"lambda": 2.0},
                "computer_lab": {"p": 0.05},
                "hallway": {"p": 0.05},
            },
        },
        "stapler": {
            "synonyms": ["staple gun"],
            "default": {"p": default_p},
            "given_category": {"office": {"p": typical}},
        },
        "toilet_paper": {
            "label": "toilet paper",
            "synonyms": ["toilet roll", "bathroom tissue"],
            "default": {"p": 0.01},
            "given_category": {"bathroom": {"p": 0.95}},
        },
    }

    data = {
        "schema_version": 1,
        "name": "office",
        "description": (
            "Office environment of Pronobis & Jensfelt, ICRA 2012 (Sec. VII-A): 11 room categories, 3 shapes, 3 sizes, "
            "7 appearances, 6 object classes, doorway property, connectivity and the human-assertion model."
        ),
        "provenance": {
            "generated_by": "semgraph.ontology.cogx_import.build_office_ontology",
            "paper": "A. Pronobis, P. Jensfelt, Large-scale Semantic Mapping and Reasoning with Heterogeneous "
            "Modalities, ICRA 2012",
            "sources": {
                "cogx_semmap": {
                    "file": f"cogx/{SEMMAP_XML}",
                    "repository": "marc-hanheide/cogx",
                    "path": "code/subarchitectures/default.sa/trunk/config/" + SEMMAP_XML,
                    "commit": _COMMITS[SEMMAP_XML],
                    "used_for": [
                        "connectivity (all potentials and default, unchanged)",
                        "properties.shape, properties.size, properties.appearance (all rows and defaults, unchanged)",
                        "object_defaults.default (default_object_existence_probability)",
                        "object_defaults.detector (default_object_observation_model)",
                        "objects.book.detector (object_observation_models, relation in-room)",
                    ],
                },
                "omics_cooc": {
                    "file": f"cogx/{COOC_NT}",
                    "commit": _COMMITS[COOC_NT],
                    "used_for": ["objects.cereal_box.given_category.kitchen (cereal_box in kitchen 0.7)",
                                 "objects.stapler.given_category.office (0.7, the value every OMICS pair gets)"],
                },
                "omics_objloc": {
                    "file": f"cogx/{OBJLOC_NT}",
                    "commit": _COMMITS[OBJLOC_NT],
                    "used_for": ["objects.cereal_box.given_category (bathroom, computer_lab, hallway, office, "
                                 "conference_hall <- lecture_hall)"],
                },
                "omics_thingloc": {
                    "file": f"cogx/{THINGLOC_NT}",
                    "commit": _COMMITS[THINGLOC_NT],
                    "used_for": ["which rooms are typical for stapler (Office), computer (Laptop_computer: Office, "
                                 "Computer_room), book (Notebook: Office) -- qualitative, no numbers"],
                },
                "cold_stockholm": {
                    "file": "cold/cold-groundtruth/Stockholm + cold/cold-topomaps/Stockholm (floors 4, 5, 7)",
                    "used_for": [
                        "categories.*.prior: room counts per category, Laplace alpha = 1 (COLD codes mapped by "
                        "semgraph.ontology.learning.COLD_TO_OFFICE; MPO counted as double office, LMR as conference hall)",
                        "properties.doorway: doorway places adjoining vs. own places per category, alpha = 1",
                    ],
                    "rooms_per_category": learned.provenance["rooms_per_category"],
                },
            },
            "hand_set": {
                "why": "the sources give no number for these; values chosen from the meaning of the categories",
                "objects.computer": "expected counts (Poisson lambda) = number of people working in the room: single and "
                "professor's office 1, double office 2 (the paper's story: one computer indicates a single-person "
                "office), computer lab 6, robot lab 2; p elsewhere small (meeting rooms often have a PC)",
                "objects.book": "offices usually hold books (p = 0.8; professor's office lambda = 3, cf. Fig. 1 'double "
                "office with multiple books'); labs and meeting rooms sometimes (0.2-0.3); default 0.1 (CogX default)",
                "objects.robot": "robot labs hold about two robots (lambda = 2); rarely elsewhere (0.01-0.05)",
                "objects.stapler": "OMICS lists stapler as typical of offices (thingloc); p = 0.7 as for OMICS pairs",
                "objects.toilet_paper": "(almost) always in bathrooms (0.95), almost never elsewhere (0.01)",
                "categories.*.is_a, synonyms": "taxonomy of the paper: three office types share office-like appearance, "
                "two labs lab-like, meeting room and conference hall meeting-room-like",
            },
            "notes": [
                "CogX probability rows are kept as written; rows like 0.33333 x 3 or 0.143 x 7 are within the "
                "validation tolerance and are re-normalised by the accessors",
                "objloc scores are OMICS-bootstrapped object-in-room scores; zeros are kept (lambda = 0: the object "
                "is never expected there, detections are explained by the detector's false-positive rate)",
                "the paper's human-assertion potential: 0.8 on the matching category, 0.2 spread evenly",
            ],
        },
        "categories": categories,
        "abstract_categories": abstract,
        "properties": props,
        "object_defaults": {"default": {"p": default_p}, "detector": {"true_positive": tp, "true_negative": tn}},
        "objects": objects,
        "connectivity": {
            "description": "phi_rc from CogX default knowledge (potentials, symmetric)",
            "default": xml["connectivity_default"],
            "given_category": conn,
        },
        "assertions": {"match": 0.8, "description": "0.8 on the asserted value, 0.2 spread evenly (paper Sec. VI-B)"},
    }
    return ontology_from_dict(data)


# --------------------------------------------------------------------------------------------------
# home.yaml

HOME_CATEGORIES = ["office", "kitchen", "living_room", "garage", "hallway", "utility_closet", "bedroom", "bathroom"]

#: OMICS (thingloc) room names -> home.yaml categories.
OMICS_TO_HOME = {
    "Office": "office",
    "Study_room": "office",
    "Den": "office",
    "Kitchen": "kitchen",
    "Living_room": "living_room",
    "Family_room": "living_room",
    "Sitting_room": "living_room",
    "Garage": "garage",
    "Foyer": "hallway",
    "Utility_room": "utility_closet",
    "Laundry": "utility_closet",
    "Closet": "utility_closet",
    "Closet_room": "utility_closet",
    "Bedroom": "bedroom",
    "Children_s_room": "bedroom",
    "Guest_room": "bedroom",
    "Bathroom": "bathroom",
    "Washroom": "bathroom",
    "Restroom": "bathroom",
}

#: OMICS objects used in home.yaml (object name -> thingloc subject).
HOME_OMICS_OBJECTS = {
    "alarm_clock": "Alarm_clock",
    "pillow": "Pillow",
    "bedside_lamp": "Bedside_lamp",
    "shampoo_bottle": "Shampoo_bottle",
    "blow_dryer": "Blow_dryer",
    "soap": "Soap_container",
    "toaster": "Toaster",
    "frying_pan": "Frying_pan",
    "coffee_machine": "Coffee_machine",
    "printer": "Printer",
    "laptop": "Laptop_computer",
    "stapler": "Stapler",
    "power_drill": "Power_drill",
    "vacuum_cleaner": "Vacuum_cleaner",
    "iron": "Iron",
    "detergent": "Detergent",
    "bookshelf": "Bookshelf",
    "piano": "Piano",
}

#: COCO household classes (the detector classes of Hwang et al.) with the rooms they are typical of
#: (hand-assigned, not in OMICS).
HOME_COCO_TYPICAL = {
    "toilet": ["bathroom"],
    "sink": ["bathroom", "kitchen"],
    "bed": ["bedroom"],
    "refrigerator": ["kitchen"],
    "oven": ["kitchen"],
    "microwave": ["kitchen"],
    "dining_table": ["kitchen"],
    "couch": ["living_room"],
    "tv": ["living_room", "bedroom"],
    "remote": ["living_room"],
    "car": ["garage"],
    "bicycle": ["garage"],
}


def build_home_ontology(data_root: str | Path | None = None) -> Ontology:
    """The residential ontology of Hwang et al. (IEEE Access 2018, Table 1): 8 categories with household
    objects; object-room typicality from OMICS (CogX ``dora_omics_thingloc.nt``) and COCO classes."""

    cdir = _cogx_dir(data_root)
    thingloc = parse_nt(cdir / THINGLOC_NT)
    cooc = parse_nt(cdir / COOC_NT)
    typical_p = max(v for *_x, v in cooc if v is not None)  # 0.7
    xml = parse_semmap_xml(cdir / SEMMAP_XML)
    default_p = xml["object_existence_default"]  # 0.1
    tp, tn = xml["default_detector"]

    objects = {}
    for name, subj in HOME_OMICS_OBJECTS.items():
        rooms = sorted({OMICS_TO_HOME[o] for s, _p, o, _v in thingloc if s == subj and o in OMICS_TO_HOME},
                       key=HOME_CATEGORIES.index)
        if not rooms:
            raise ValueError(f"{THINGLOC_NT}: {subj} has no room that maps to a home category")
        objects[name] = {"default": {"p": default_p}, "given_category": {r: {"p": typical_p} for r in rooms}}
    for name, rooms in HOME_COCO_TYPICAL.items():
        objects[name] = {"default": {"p": 0.02}, "given_category": {r: {"p": 0.9} for r in rooms}}
    objects["toilet"]["given_category"]["bathroom"] = {"p": 0.95}
    objects["laptop"]["synonyms"] = ["computer", "notebook computer"]
    objects["tv"]["synonyms"] = ["television", "tvmonitor"]
    objects["couch"]["synonyms"] = ["sofa"]
    objects["refrigerator"]["synonyms"] = ["fridge"]
    objects["remote"]["synonyms"] = ["tv remote", "remote control"]

    # shape / size: hand-set with the office.yaml pattern (0.6 typical value, 0.3 / 0.1 the others)
    def row(values, typical, second):
        out = {v: 0.1 for v in values}
        out[typical] = 0.6
        out[second] = 0.3
        return out

    shapes = ["elongated", "rectangular", "square"]
    sizes = ["small", "medium", "large"]
    shape_rows = {
        "office": row(shapes, "rectangular", "square"),
        "kitchen": row(shapes, "rectangular", "square"),
        "living_room": row(shapes, "rectangular", "square"),
        "garage": row(shapes, "rectangular", "square"),
        "hallway": row(shapes, "elongated", "rectangular"),
        "utility_closet": row(shapes, "square", "rectangular"),
        "bedroom": row(shapes, "square", "rectangular"),
        "bathroom": row(shapes, "square", "rectangular"),
    }
    size_rows = {
        "office": row(sizes, "medium", "small"),
        "kitchen": row(sizes, "medium", "large"),
        "living_room": row(sizes, "large", "medium"),
        "garage": row(sizes, "large", "medium"),
        "hallway": row(sizes, "medium", "large"),
        "utility_closet": row(sizes, "small", "medium"),
        "bedroom": row(sizes, "medium", "large"),
        "bathroom": row(sizes, "small", "medium"),
    }
    conn = {
        "office": {"hallway": 1.0, "living_room": 0.5},
        "kitchen": {"hallway": 1.0, "living_room": 1.0, "utility_closet": 0.5, "garage": 0.25},
        "living_room": {"hallway": 1.0, "bedroom": 0.25},
        "garage": {"hallway": 0.5, "utility_closet": 0.5},
        "hallway": {"hallway": 0.5, "utility_closet": 1.0, "bedroom": 1.0, "bathroom": 1.0},
        "bedroom": {"bathroom": 0.5},
    }
    categories = {
        "office": {"is_a": ["room"], "label": "office", "synonyms": ["home office", "study", "den"]},
        "kitchen": {"is_a": ["room"], "synonyms": ["kitchenette", "pantry"]},
        "living_room": {"is_a": ["room"], "label": "living room", "synonyms": ["lounge", "family room", "sitting room"]},
        "garage": {"is_a": ["room"], "synonyms": ["carport"]},
        "hallway": {"is_a": ["room"], "synonyms": ["corridor", "hall", "foyer", "entrance"]},
        "utility_closet": {"is_a": ["room"], "label": "utility closet",
                           "synonyms": ["utility room", "closet", "laundry", "storage room"]},
        "bedroom": {"is_a": ["room"], "synonyms": ["guest room", "children's room", "nursery"]},
        "bathroom": {"is_a": ["room"], "synonyms": ["toilet", "restroom", "washroom", "wc"]},
    }
    data = {
        "schema_version": 1,
        "name": "home",
        "description": "Residential environment of Hwang et al., IEEE Access 2018 (Table 1): 8 room categories "
        "with household objects.",
        "provenance": {
            "generated_by": "semgraph.ontology.cogx_import.build_home_ontology",
            "paper": "Hwang et al., Hierarchical Semantic Mapping Using Convolutional Neural Networks for "
            "Intelligent Service Robotics, IEEE Access 2018 (Table 1: 8 residential room classes)",
            "sources": {
                "omics_thingloc": {
                    "file": f"cogx/{THINGLOC_NT}",
                    "commit": _COMMITS[THINGLOC_NT],
                    "used_for": "which rooms each OMICS object is typical of (objects: "
                    + ", ".join(HOME_OMICS_OBJECTS) + "); OMICS room names mapped by OMICS_TO_HOME",
                },
                "omics_cooc": {
                    "file": f"cogx/{COOC_NT}",
                    "commit": _COMMITS[COOC_NT],
                    "used_for": "p = 0.7 for a typical object-room pair (the value CogX gives every OMICS pair)",
                },
                "cogx_semmap": {
                    "file": f"cogx/{SEMMAP_XML}",
                    "commit": _COMMITS[SEMMAP_XML],
                    "used_for": "object_defaults (existence p = 0.1, detector 0.8 / 0.8)",
                },
            },
            "hand_set": {
                "why": "no residential annotated maps or tables are in the shared data",
                "coco_objects": "COCO household classes the paper's YOLOv2 detector was trained on ("
                + ", ".join(HOME_COCO_TYPICAL) + "): p = 0.9 in the rooms they define (toilet 0.95 in bathrooms), "
                "0.02 elsewhere",
                "shape, size": "0.6 on the typical value, 0.3 on the next likely, 0.1 on the other (office.yaml pattern)",
                "connectivity": "1 for the usual links (hallway to rooms, kitchen-living room), 0.5 / 0.25 for less "
                "common ones, default 0.1 (the CogX default)",
            },
        },
        "categories": categories,
        "abstract_categories": {"room": {"description": "any room (root of the taxonomy)"}},
        "properties": {
            "shape": {"values": shapes, "default": {v: 0.33333 for v in shapes}, "given_category": shape_rows},
            "size": {"values": sizes, "default": {v: 0.33333 for v in sizes}, "given_category": size_rows},
        },
        "object_defaults": {"default": {"p": default_p}, "detector": {"true_positive": tp, "true_negative": tn}},
        "objects": objects,
        "connectivity": {"default": 0.1, "given_category": conn},
        "assertions": {"match": 0.8},
    }
    return ontology_from_dict(data)


def write_bundled_ontologies(out_dir: str | Path | None = None, data_root: str | Path | None = None) -> list[Path]:
    """Write ``office.yaml`` and ``home.yaml`` (default: :func:`semgraph.config.ontology_dir`)."""

    out = Path(out_dir) if out_dir is not None else ontology_dir()
    out.mkdir(parents=True, exist_ok=True)
    return [
        save_ontology(build_office_ontology(data_root), out / "office.yaml"),
        save_ontology(build_home_ontology(data_root), out / "home.yaml"),
    ]


if __name__ == "__main__":  # pragma: no cover
    for p in write_bundled_ontologies(sys.argv[1] if len(sys.argv) > 1 else None):
        print(p)
