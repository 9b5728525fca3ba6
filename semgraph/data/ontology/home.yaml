# semgraph ontology 'home' (schema version 1; see semgraph/data/ontology/README.md)
schema_version: 1
name: home
description: 'Residential environment of Hwang et al., IEEE Access 2018 (Table 1): 8 room categories with household objects.'
provenance:
  generated_by: semgraph.ontology.cogx_import.build_home_ontology
  paper: 'Hwang et al., Hierarchical Semantic Mapping Using Convolutional Neural Networks for Intelligent Service Robotics,
    IEEE Access 2018 (Table 1: 8 residential room classes)'
  sources:
    omics_thingloc:
      file: cogx/dora_omics_thingloc.nt
      commit: 998b10cbb254cccb811db12a4f78b8c1fa386040
      used_for: 'which rooms each OMICS object is typical of (objects: alarm_clock, pillow, bedside_lamp, shampoo_bottle,
        blow_dryer, soap, toaster, frying_pan, coffee_machine, printer, laptop, stapler, power_drill, vacuum_cleaner, iron,
        detergent, bookshelf, piano); OMICS room names mapped by OMICS_TO_HOME'
    omics_cooc:
      file: cogx/omics-locations-coocmatrix-subset1.nt
      commit: 8bae89839b2208df6cd53f27313f15118176bf55
      used_for: p = 0.7 for a typical object-room pair (the value CogX gives every OMICS pair)
    cogx_semmap:
      file: cogx/default_knowledge-semmap.xml
      commit: 885e142483095466cbeed981af265f378a4ce112
      used_for: object_defaults (existence p = 0.1, detector 0.8 / 0.8)
  hand_set:
    why: no residential annotated maps or tables are in the shared data
    coco_objects: 'COCO household classes the paper''s YOLOv2 detector was trained on (toilet, sink, bed, refrigerator, oven,
      microwave, dining_table, couch, tv, remote, car, bicycle): p = 0.9 in the rooms they define (toilet 0.95 in bathrooms),
      0.02 elsewhere'
    shape, size: 0.6 on the typical value, 0.3 on the next likely, 0.1 on the other (office.yaml pattern)
    connectivity: 1 for the usual links (hallway to rooms, kitchen-living room), 0.5 / 0.25 for less common ones, default
      0.1 (the CogX default)
categories:
  office:
    label: office
    is_a: [room]
    synonyms: [home office, study, den]
  kitchen:
    is_a: [room]
    synonyms: [kitchenette, pantry]
  living_room:
    label: living room
    is_a: [room]
    synonyms: [lounge, family room, sitting room]
  garage:
    is_a: [room]
    synonyms: [carport]
  hallway:
    is_a: [room]
    synonyms: [corridor, hall, foyer, entrance]
  utility_closet:
    label: utility closet
    is_a: [room]
    synonyms: [utility room, closet, laundry, storage room]
  bedroom:
    is_a: [room]
    synonyms: [guest room, children's room, nursery]
  bathroom:
    is_a: [room]
    synonyms: [toilet, restroom, washroom, wc]
abstract_categories:
  room:
    description: any room (root of the taxonomy)
properties:
  shape:
    values: [elongated, rectangular, square]
    default: {elongated: 0.33333, rectangular: 0.33333, square: 0.33333}
    given_category:
      office: {elongated: 0.1, rectangular: 0.6, square: 0.3}
      kitchen: {elongated: 0.1, rectangular: 0.6, square: 0.3}
      living_room: {elongated: 0.1, rectangular: 0.6, square: 0.3}
      garage: {elongated: 0.1, rectangular: 0.6, square: 0.3}
      hallway: {elongated: 0.6, rectangular: 0.3, square: 0.1}
      utility_closet: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      bedroom: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      bathroom: {elongated: 0.1, rectangular: 0.3, square: 0.6}
  size:
    values: [small, medium, large]
    default: {small: 0.33333, medium: 0.33333, large: 0.33333}
    given_category:
      office: {small: 0.3, medium: 0.6, large: 0.1}
      kitchen: {small: 0.1, medium: 0.6, large: 0.3}
      living_room: {small: 0.1, medium: 0.3, large: 0.6}
      garage: {small: 0.1, medium: 0.3, large: 0.6}
      hallway: {small: 0.1, medium: 0.6, large: 0.3}
      utility_closet: {small: 0.6, medium: 0.3, large: 0.1}
      bedroom: {small: 0.1, medium: 0.6, large: 0.3}
      bathroom: {small: 0.6, medium: 0.3, large: 0.1}
object_defaults:
  default: {p: 0.1}
  detector: {true_positive: 0.8, true_negative: 0.8}
objects:
  alarm_clock:
    default: {p: 0.1}
    given_category:
      kitchen: {p: 0.7}
      bedroom: {p: 0.7}
  pillow:
    default: {p: 0.1}
    given_category:
      bedroom: {p: 0.7}
  bedside_lamp:
    default: {p: 0.1}
    given_category:
      bedroom: {p: 0.7}
  shampoo_bottle:
    default: {p: 0.1}
    given_category:
      bathroom: {p: 0.7}
  blow_dryer:
    default: {p: 0.1}
    given_category:
      bathroom: {p: 0.7}
  soap:
    default: {p: 0.1}
    given_category:
      bathroom: {p: 0.7}
  toaster:
    default: {p: 0.1}
    given_category:
      kitchen: {p: 0.7}
      utility_closet: {p: 0.7}
  frying_pan:
    default: {p: 0.1}
    given_category:
      kitchen: {p: 0.7}
  coffee_machine:
    default: {p: 0.1}
    given_category:
      office: {p: 0.7}
      kitchen: {p: 0.7}
  printer:
    default: {p: 0.1}
    given_category:
      office: {p: 0.7}
  laptop:
    synonyms: [computer, notebook computer]
    default: {p: 0.1}
    given_category:
      office: {p: 0.7}
  stapler:
    default: {p: 0.1}
    given_category:
      office: {p: 0.7}
  power_drill:
    default: {p: 0.1}
    given_category:
      garage: {p: 0.7}
      utility_closet: {p: 0.7}
  vacuum_cleaner:
    default: {p: 0.1}
    given_category:
      utility_closet: {p: 0.7}
  iron:
    default: {p: 0.1}
    given_category:
      kitchen: {p: 0.7}
      utility_closet: {p: 0.7}
  detergent:
    default: {p: 0.1}
    given_category:
      utility_closet: {p: 0.7}
      bathroom: {p: 0.7}
  bookshelf:
    default: {p: 0.1}
    given_category:
      office: {p: 0.7}
      kitchen: {p: 0.7}
      living_room: {p: 0.7}
      hallway: {p: 0.7}
  piano:
    default: {p: 0.1}
    given_category:
      living_room: {p: 0.7}
      bedroom: {p: 0.7}
  toilet:
    default: {p: 0.02}
    given_category:
      bathroom: {p: 0.95}
  sink:
    default: {p: 0.02}
    given_category:
      bathroom: {p: 0.9}
      kitchen: {p: 0.9}
  bed:
    default: {p: 0.02}
    given_category:
      bedroom: {p: 0.9}
  refrigerator:
    synonyms: [fridge]
    default: {p: 0.02}
    given_category:
      kitchen: {p: 0.9}
  oven:
    default: {p: 0.02}
    given_category:
      kitchen: {p: 0.9}
  microwave:
    default: {p: 0.02}
    given_category:
      kitchen: {p: 0.9}
  dining_table:
    default: {p: 0.02}
    given_category:
      kitchen: {p: 0.9}
  couch:
    synonyms: [sofa]
    default: {p: 0.02}
    given_category:
      living_room: {p: 0.9}
  tv:
    synonyms: [television, tvmonitor]
    default: {p: 0.02}
    given_category:
      living_room: {p: 0.9}
      bedroom: {p: 0.9}
  remote:
    synonyms: [tv remote, remote control]
    default: {p: 0.02}
    given_category:
      living_room: {p: 0.9}
  car:
    default: {p: 0.02}
    given_category:
      garage: {p: 0.9}
  bicycle:
    default: {p: 0.02}
    given_category:
      garage: {p: 0.9}
connectivity:
  default: 0.1
  given_category:
    office: {hallway: 1.0, living_room: 0.5}
    kitchen: {hallway: 1.0, living_room: 1.0, utility_closet: 0.5, garage: 0.25}
    living_room: {hallway: 1.0, bedroom: 0.25}
    garage: {hallway: 0.5, utility_closet: 0.5}
    hallway: {hallway: 0.5, utility_closet: 1.0, bedroom: 1.0, bathroom: 1.0}
    bedroom: {bathroom: 0.5}
assertions: {match: 0.8}
