# semgraph world model 'office_world' (format: semgraph/simulation/world_model.py)
#
# What the SIMULATED parts of an office building are like, independently of any ontology: per COLD
# room type (the room code of the COLD annotation), how rooms of that type look to a general
# appearance classifier and how many objects of each class they hold; and how reliable the
# simulated object detector is.  The simulator draws every room's look and objects from here, so a
# conceptual map evaluated in such a world is NOT graded against its own tables.
format: semgraph-world-1
name: office_world
description: >-
  Office buildings of the COLD kind (university research groups: offices, labs, meeting rooms,
  corridors, service rooms).  Hand-set world model for the simulated parts of the evaluation.
provenance:
  author: semgraph developers (issue 10), 2026
  method: >-
    Hand-set from what the room types are used for (a one-person office holds one workplace, a
    two-person office two, ...) and from the paper's own description of appearance confusions
    (offices, labs and meeting rooms share visual features; anterooms look like corridors).
    Written WITHOUT looking at the tables of ontology/office.yaml and never generated from them:
    the count distributions are explicit probability mass functions (not Poisson), the room looks
    are spread over neighbouring appearances, and the detector rates differ per class from the
    ontology's CogX detector model.  Nothing here is measured: these are assumptions of the
    simulated world, and any figure obtained in it is a figure about this world.
  sources:
    - 'Pronobis & Jensfelt, ICRA 2012, Sec. VII-A: the 7 general appearances (anteroom-like, bathroom-like,
      hallway-like, kitchen-like, lab-like, meetingroom-like, office-like) and that offices, labs and
      meeting rooms share appearance'
    - 'Pronobis & Jensfelt, ICRA 2012, Table II: 84.9 % class-averaged rate of the CRFH + BOW-SURF
      appearance classifier, used as the per-frame recognition rate (a simulation PARAMETER)'
    - 'COLD room codes and names: cold/categories/full.yaml of the GraphSPN COLD layout (shared data)'
  not_derived_from: ontology/office.yaml (CogX default knowledge), any learned ontology
  history:
    - >-
      v1 (first trial on one sequence, not used for any committed figure): 20-35 % of the rooms of each type
      drew an atypical look and the classifier's errors were uniform.  Revised before any committed run to
      follow how the paper annotated appearance (each room gets its category group's general appearance,
      Sec. VII-A): atypical rooms are now rare (3-15 %), and the per-frame errors go to similar-looking
      appearances.
# The per-frame appearance classifier: P(reported appearance | the room's true look), one draw per
# frame.  Its diagonal averages 0.849, the paper's class-averaged rate (a PARAMETER taken from the
# paper, not a result); the errors go to similar-looking appearances (hand-set).
classifier:
  appearance_rate: 0.849
  source: Pronobis & Jensfelt, ICRA 2012, Table II (CRFH + BOW-SURF, 84.9 %); parameter, not measured here
  confusion:
    anteroom: {anteroom: 0.78, hallway: 0.1, office: 0.06, meeting_room: 0.03, bathroom: 0.03}
    bathroom: {bathroom: 0.92, kitchen: 0.04, anteroom: 0.04}
    hallway: {hallway: 0.9, anteroom: 0.08, office: 0.02}
    kitchen: {kitchen: 0.82, meeting_room: 0.06, lab: 0.04, anteroom: 0.04, bathroom: 0.04}
    lab: {lab: 0.82, office: 0.1, meeting_room: 0.06, kitchen: 0.02}
    meeting_room: {meeting_room: 0.8, office: 0.1, lab: 0.06, kitchen: 0.04}
    office: {office: 0.9, meeting_room: 0.05, lab: 0.04, anteroom: 0.01}
appearances: [anteroom, bathroom, hallway, kitchen, lab, meeting_room, office]
objects: [book, cereal_box, computer, robot, stapler, toilet_paper]
# Simulated detector: P(detected in a frame | object in view, unoccluded).  Small objects are
# harder (staplers, books); robots and computers are large.
detector:
  book: 0.55
  cereal_box: 0.65
  computer: 0.75
  robot: 0.9
  stapler: 0.45
  toilet_paper: 0.6
# COLD codes that are not rooms: they get no look and no objects.
not_rooms:
  DW: doorway (a door passage annotated as its own region; the mapper models doorways as a place property)
  UN: unknown / unlabelled nodes
  OC: occluded nodes
# Per room type: `looks` = P(the room's general appearance) (one draw per room: a given room
# keeps its look; atypical looks -- a kitchen furnished like a meeting room -- are rare),
# `objects` = {class: {count: probability}} (classes left out: never present).
room_types:
  1PO:
    name: one-person office
    looks: {office: 0.92, meeting_room: 0.04, lab: 0.04}
    objects:
      computer: {0: 0.05, 1: 0.75, 2: 0.2}
      book: {0: 0.2, 1: 0.3, 2: 0.3, 3: 0.2}
      stapler: {0: 0.45, 1: 0.55}
      cereal_box: {0: 0.95, 1: 0.05}
  OF:
    name: office (unspecified)
    looks: {office: 0.92, meeting_room: 0.04, lab: 0.04}
    objects:
      computer: {0: 0.05, 1: 0.6, 2: 0.35}
      book: {0: 0.2, 1: 0.3, 2: 0.3, 3: 0.2}
      stapler: {0: 0.45, 1: 0.55}
  2PO:
    name: two-person office
    looks: {office: 0.92, meeting_room: 0.04, lab: 0.04}
    objects:
      computer: {1: 0.15, 2: 0.6, 3: 0.2, 4: 0.05}
      book: {0: 0.15, 1: 0.25, 2: 0.3, 3: 0.3}
      stapler: {0: 0.3, 1: 0.6, 2: 0.1}
      cereal_box: {0: 0.93, 1: 0.07}
  MPO:
    name: multi-person office
    looks: {office: 0.9, lab: 0.06, meeting_room: 0.04}
    objects:
      computer: {2: 0.2, 3: 0.4, 4: 0.4}
      book: {0: 0.1, 1: 0.2, 2: 0.3, 3: 0.4}
      stapler: {0: 0.2, 1: 0.5, 2: 0.3}
      cereal_box: {0: 0.9, 1: 0.1}
  LO:
    name: large office
    looks: {office: 0.9, lab: 0.06, meeting_room: 0.04}
    objects:
      computer: {2: 0.15, 3: 0.35, 4: 0.3, 5: 0.2}
      book: {0: 0.1, 1: 0.2, 2: 0.3, 3: 0.4}
      stapler: {0: 0.2, 1: 0.5, 2: 0.3}
  PRO:
    name: professor's office
    looks: {office: 0.9, meeting_room: 0.1}
    objects:
      computer: {1: 0.6, 2: 0.4}
      book: {1: 0.1, 2: 0.2, 3: 0.3, 4: 0.2, 5: 0.2}
      stapler: {0: 0.3, 1: 0.7}
  CR:
    name: corridor
    looks: {hallway: 0.95, anteroom: 0.05}
    objects:
      computer: {0: 0.97, 1: 0.03}
      book: {0: 0.95, 1: 0.05}
      robot: {0: 0.95, 1: 0.05}
      cereal_box: {0: 0.98, 1: 0.02}
  AT:
    name: anteroom
    looks: {anteroom: 0.85, hallway: 0.15}
    objects:
      computer: {0: 0.9, 1: 0.1}
      book: {0: 0.85, 1: 0.15}
      stapler: {0: 0.9, 1: 0.1}
  ST:
    name: stairs
    looks: {hallway: 0.7, anteroom: 0.3}
    objects: {}
  EV:
    name: elevator
    looks: {hallway: 0.7, anteroom: 0.3}
    objects: {}
  BA:
    name: bathroom
    looks: {bathroom: 0.97, kitchen: 0.03}
    objects:
      toilet_paper: {0: 0.05, 1: 0.6, 2: 0.35}
      book: {0: 0.98, 1: 0.02}
  KT:
    name: kitchen
    looks: {kitchen: 0.9, meeting_room: 0.1}
    objects:
      cereal_box: {0: 0.35, 1: 0.4, 2: 0.25}
      computer: {0: 0.97, 1: 0.03}
      book: {0: 0.9, 1: 0.1}
  MR:
    name: meeting room
    looks: {meeting_room: 0.88, office: 0.12}
    objects:
      computer: {0: 0.6, 1: 0.35, 2: 0.05}
      book: {0: 0.7, 1: 0.2, 2: 0.1}
      stapler: {0: 0.85, 1: 0.15}
  LMR:
    name: large meeting room
    looks: {meeting_room: 0.9, lab: 0.1}
    objects:
      computer: {0: 0.4, 1: 0.5, 2: 0.1}
      book: {0: 0.8, 1: 0.2}
  CF:
    name: conference room
    looks: {meeting_room: 0.9, lab: 0.1}
    objects:
      computer: {0: 0.4, 1: 0.5, 2: 0.1}
      book: {0: 0.8, 1: 0.2}
  RL:
    name: robot lab
    looks: {lab: 0.9, office: 0.1}
    objects:
      robot: {0: 0.1, 1: 0.3, 2: 0.35, 3: 0.25}
      computer: {1: 0.2, 2: 0.4, 3: 0.3, 4: 0.1}
      book: {0: 0.6, 1: 0.3, 2: 0.1}
  LAB:
    name: lab
    looks: {lab: 0.9, office: 0.1}
    objects:
      computer: {1: 0.2, 2: 0.3, 3: 0.3, 4: 0.2}
      robot: {0: 0.7, 1: 0.3}
      book: {0: 0.6, 1: 0.4}
  TR:
    name: terminal room
    looks: {lab: 0.9, office: 0.1}
    objects:
      computer: {3: 0.1, 4: 0.2, 5: 0.2, 6: 0.2, 8: 0.2, 10: 0.1}
      book: {0: 0.7, 1: 0.3}
  LR:
    name: living room (domestic-robot lab)
    looks: {lab: 0.5, meeting_room: 0.3, kitchen: 0.2}
    objects:
      robot: {0: 0.5, 1: 0.5}
      computer: {0: 0.5, 1: 0.5}
      book: {0: 0.5, 1: 0.3, 2: 0.2}
      cereal_box: {0: 0.7, 1: 0.3}
  WS:
    name: workshop
    looks: {lab: 0.7, anteroom: 0.3}
    objects:
      robot: {0: 0.6, 1: 0.4}
      computer: {0: 0.5, 1: 0.5}
  UT:
    name: utility room
    looks: {anteroom: 0.4, office: 0.3, lab: 0.2, hallway: 0.1}
    objects:
      computer: {0: 0.8, 1: 0.2}
      stapler: {0: 0.6, 1: 0.4}
  PT:
    name: printer room
    looks: {anteroom: 0.4, office: 0.3, lab: 0.2, hallway: 0.1}
    objects:
      computer: {0: 0.8, 1: 0.2}
      stapler: {0: 0.6, 1: 0.4}
      book: {0: 0.8, 1: 0.2}
  PA:
    name: printer area
    looks: {hallway: 0.4, anteroom: 0.3, office: 0.3}
    objects:
      computer: {0: 0.8, 1: 0.2}
      stapler: {0: 0.6, 1: 0.4}
