# semgraph ontology 'office' (schema version 1; see semgraph/data/ontology/README.md)
schema_version: 1
name: office
description: 'Office environment of Pronobis & Jensfelt, ICRA 2012 (Sec. VII-A): 11 room categories, 3 shapes, 3 sizes, 7
  appearances, 6 object classes, doorway property, connectivity and the human-assertion model.'
provenance:
  generated_by: semgraph.ontology.cogx_import.build_office_ontology
  paper: A. Pronobis, P. Jensfelt, Large-scale Semantic Mapping and Reasoning with Heterogeneous Modalities, ICRA 2012
  sources:
    cogx_semmap:
      file: cogx/default_knowledge-semmap.xml
      repository: marc-hanheide/cogx
      path: code/subarchitectures/default.sa/trunk/config/default_knowledge-semmap.xml
      commit: 885e142483095466cbeed981af265f378a4ce112
      used_for:
      - connectivity (all potentials and default, unchanged)
      - properties.shape, properties.size, properties.appearance (all rows and defaults, unchanged)
      - object_defaults.default (default_object_existence_probability)
      - object_defaults.detector (default_object_observation_model)
      - objects.book.detector (object_observation_models, relation in-room)
    omics_cooc:
      file: cogx/omics-locations-coocmatrix-subset1.nt
      commit: 8bae89839b2208df6cd53f27313f15118176bf55
      used_for:
      - objects.cereal_box.given_category.kitchen (cereal_box in kitchen 0.7)
      - objects.stapler.given_category.office (0.7, the value every OMICS pair gets)
    omics_objloc:
      file: cogx/objloc-defaults-subset1.nt
      commit: 3201e397b0910557d6d4ae9698cda0038ccdb0ee
      used_for:
      - objects.cereal_box.given_category (bathroom, computer_lab, hallway, office, conference_hall <- lecture_hall)
    omics_thingloc:
      file: cogx/dora_omics_thingloc.nt
      commit: 998b10cbb254cccb811db12a4f78b8c1fa386040
      used_for:
      - 'which rooms are typical for stapler (Office), computer (Laptop_computer: Office, Computer_room), book (Notebook:
        Office) -- qualitative, no numbers'
    cold_stockholm:
      file: cold/cold-groundtruth/Stockholm + cold/cold-topomaps/Stockholm (floors 4, 5, 7)
      used_for:
      - 'categories.*.prior: room counts per category, Laplace alpha = 1 (COLD codes mapped by semgraph.ontology.learning.COLD_TO_OFFICE;
        MPO counted as double office, LMR as conference hall)'
      - 'properties.doorway: doorway places adjoining vs. own places per category, alpha = 1'
      rooms_per_category: {anteroom: 3, bathroom: 3, computer_lab: 0, robot_lab: 2, conference_hall: 1, hallway: 3, kitchen: 1,
        meeting_room: 1, double_office: 4, single_office: 6, professors_office: 3}
  hand_set:
    why: the sources give no number for these; values chosen from the meaning of the categories
    objects.computer: 'expected counts (Poisson lambda) = number of people working in the room: single and professor''s office
      1, double office 2 (the paper''s story: one computer indicates a single-person office), computer lab 6, robot lab 2;
      p elsewhere small (meeting rooms often have a PC)'
    objects.book: offices usually hold books (p = 0.8; professor's office lambda = 3, cf. Fig. 1 'double office with multiple
      books'); labs and meeting rooms sometimes (0.2-0.3); default 0.1 (CogX default)
    objects.robot: robot labs hold about two robots (lambda = 2); rarely elsewhere (0.01-0.05)
    objects.stapler: OMICS lists stapler as typical of offices (thingloc); p = 0.7 as for OMICS pairs
    objects.toilet_paper: (almost) always in bathrooms (0.95), almost never elsewhere (0.01)
    categories.*.is_a, synonyms: 'taxonomy of the paper: three office types share office-like appearance, two labs lab-like,
      meeting room and conference hall meeting-room-like'
  notes:
  - CogX probability rows are kept as written; rows like 0.33333 x 3 or 0.143 x 7 are within the validation tolerance and
    are re-normalised by the accessors
  - 'objloc scores are OMICS-bootstrapped object-in-room scores; zeros are kept (lambda = 0: the object is never expected
    there, detections are explained by the detector''s false-positive rate)'
  - 'the paper''s human-assertion potential: 0.8 on the matching category, 0.2 spread evenly'
categories:
  anteroom:
    is_a: [room]
    synonyms: [antechamber, vestibule, ante room]
    prior: 0.105263
  bathroom:
    is_a: [room]
    synonyms: [toilet, restroom, washroom, lavatory, wc, loo]
    prior: 0.105263
  computer_lab:
    label: computer lab
    is_a: [lab]
    synonyms: [computer room, terminal room, computerlab]
    prior: 0.0263158
  robot_lab:
    label: robot lab
    is_a: [lab]
    synonyms: [robotics lab, robot laboratory, robotlab]
    prior: 0.0789474
  conference_hall:
    label: conference hall
    is_a: [meeting_space]
    synonyms: [auditorium, lecture hall, conferencehall]
    prior: 0.0526316
  hallway:
    is_a: [room]
    synonyms: [corridor, hall, passage, passageway]
    prior: 0.105263
  kitchen:
    is_a: [room]
    synonyms: [kitchenette, tea kitchen, coffee room, pantry]
    prior: 0.0526316
  meeting_room:
    label: meeting room
    is_a: [meeting_space]
    synonyms: [conference room, seminar room, meetingroom]
    prior: 0.0526316
  double_office:
    label: double office
    is_a: [office]
    synonyms: [two-person office, shared office, doubleoffice]
    prior: 0.131579
  single_office:
    label: single office
    is_a: [office]
    synonyms: [one-person office, singleoffice]
    prior: 0.184211
  professors_office:
    label: professor's office
    is_a: [office]
    synonyms: [professor office, professorsoffice]
    prior: 0.105263
abstract_categories:
  room:
    description: any room (root of the taxonomy)
    synonyms: [space, area]
  office:
    description: office-like appearance
    is_a: [room]
    synonyms: [study, workroom]
  lab:
    description: lab-like appearance
    is_a: [room]
    synonyms: [laboratory]
  meeting_space:
    label: meeting space
    description: meeting-room-like appearance
    is_a: [room]
properties:
  shape:
    description: room shape from the length ratio of a rectangle fitted to the outline
    values: [elongated, rectangular, square]
    default: {elongated: 0.33333, rectangular: 0.33333, square: 0.33333}
    given_category:
      anteroom: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      bathroom: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      computer_lab: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      robot_lab: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      conference_hall: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      hallway: {elongated: 0.6, rectangular: 0.3, square: 0.1}
      kitchen: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      meeting_room: {elongated: 0.1, rectangular: 0.6, square: 0.3}
      double_office: {elongated: 0.1, rectangular: 0.3, square: 0.6}
      single_office: {elongated: 0.1, rectangular: 0.6, square: 0.3}
      professors_office: {elongated: 0.1, rectangular: 0.3, square: 0.6}
  size:
    description: room size from the longest edge of a rectangle fitted to the outline
    values: [small, medium, large]
    default: {small: 0.33333, medium: 0.33333, large: 0.33333}
    given_category:
      anteroom: {small: 0.6, medium: 0.3, large: 0.1}
      bathroom: {small: 0.6, medium: 0.3, large: 0.1}
      computer_lab: {small: 0.1, medium: 0.3, large: 0.6}
      robot_lab: {small: 0.1, medium: 0.3, large: 0.6}
      conference_hall: {small: 0.1, medium: 0.3, large: 0.6}
      hallway: {small: 0.1, medium: 0.3, large: 0.6}
      kitchen: {small: 0.1, medium: 0.3, large: 0.6}
      meeting_room: {small: 0.2, medium: 0.6, large: 0.2}
      double_office: {small: 0.2, medium: 0.6, large: 0.2}
      single_office: {small: 0.2, medium: 0.6, large: 0.2}
      professors_office: {small: 0.2, medium: 0.6, large: 0.2}
  appearance:
    description: general visual appearance (office-like, lab-like, ...)
    values: [anteroom, bathroom, hallway, kitchen, lab, meeting_room, office]
    default: {anteroom: 0.143, bathroom: 0.143, hallway: 0.143, kitchen: 0.143, lab: 0.143, meeting_room: 0.143, office: 0.143}
    given_category:
      anteroom: {anteroom: 0.88, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.02, meeting_room: 0.02, office: 0.02}
      bathroom: {anteroom: 0.02, bathroom: 0.88, hallway: 0.02, kitchen: 0.02, lab: 0.02, meeting_room: 0.02, office: 0.02}
      computer_lab: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.88, meeting_room: 0.02, office: 0.02}
      robot_lab: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.88, meeting_room: 0.02, office: 0.02}
      conference_hall: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.02, meeting_room: 0.88, office: 0.02}
      hallway: {anteroom: 0.02, bathroom: 0.02, hallway: 0.88, kitchen: 0.02, lab: 0.02, meeting_room: 0.02, office: 0.02}
      kitchen: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.88, lab: 0.02, meeting_room: 0.02, office: 0.02}
      meeting_room: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.02, meeting_room: 0.88, office: 0.02}
      double_office: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.02, meeting_room: 0.02, office: 0.88}
      single_office: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.02, meeting_room: 0.02, office: 0.88}
      professors_office: {anteroom: 0.02, bathroom: 0.02, hallway: 0.02, kitchen: 0.02, lab: 0.02, meeting_room: 0.02, office: 0.88}
  doorway:
    description: whether a place of the room is a doorway place (COLD-Stockholm floors 4, 5, 7)
    values: [doorway, no_doorway]
    default: {doorway: 0.150615, no_doorway: 0.849385}
    given_category:
      anteroom: {doorway: 0.282443, no_doorway: 0.717557}
      bathroom: {doorway: 0.164557, no_doorway: 0.835443}
      robot_lab: {doorway: 0.0813397, no_doorway: 0.9186603}
      conference_hall: {doorway: 0.0927835, no_doorway: 0.9072165}
      hallway: {doorway: 0.235461, no_doorway: 0.764539}
      kitchen: {doorway: 0.0841121, no_doorway: 0.9158879}
      meeting_room: {doorway: 0.0769231, no_doorway: 0.9230769}
      double_office: {doorway: 0.0949555, no_doorway: 0.9050445}
      single_office: {doorway: 0.143713, no_doorway: 0.856287}
      professors_office: {doorway: 0.0919118, no_doorway: 0.9080882}
object_defaults:
  default: {p: 0.1}
  detector: {true_positive: 0.8, true_negative: 0.8}
objects:
  book:
    synonyms: [books, binder, notebook]
    default: {p: 0.1}
    given_category:
      office: {p: 0.8}
      professors_office: {lambda: 3.0}
      meeting_room: {p: 0.3}
      conference_hall: {p: 0.2}
      computer_lab: {p: 0.3}
      robot_lab: {p: 0.3}
    detector: {true_positive: 0.9, true_negative: 0.7}
  cereal_box:
    label: cereal box
    synonyms: [cereal, cornflakes]
    default: {p: 0.1}
    given_category:
      kitchen: {p: 0.7}
      bathroom: {p: 0.052683067}
      computer_lab: {p: 0.015620515}
      hallway: {p: 0.028160283}
      office: {p: 0.10920405}
      conference_hall: {p: 0.0}
  computer:
    synonyms: [pc, desktop, laptop, workstation, monitor]
    default: {p: 0.1}
    given_category:
      single_office: {lambda: 1.0}
      double_office: {lambda: 2.0}
      professors_office: {lambda: 1.0}
      computer_lab: {lambda: 6.0}
      robot_lab: {lambda: 2.0}
      meeting_room: {p: 0.3}
      conference_hall: {p: 0.5}
      kitchen: {p: 0.02}
      bathroom: {p: 0.01}
      hallway: {p: 0.02}
      anteroom: {p: 0.05}
  robot:
    synonyms: [mobile robot, robot arm, manipulator]
    default: {p: 0.01}
    given_category:
      robot_lab: {lambda: 2.0}
      computer_lab: {p: 0.05}
      hallway: {p: 0.05}
  stapler:
    synonyms: [staple gun]
    default: {p: 0.1}
    given_category:
      office: {p: 0.7}
  toilet_paper:
    label: toilet paper
    synonyms: [toilet roll, bathroom tissue]
    default: {p: 0.01}
    given_category:
      bathroom: {p: 0.95}
connectivity:
  description: phi_rc from CogX default knowledge (potentials, symmetric)
  default: 0.1
  given_category:
    anteroom: {bathroom: 1.0, hallway: 1.0}
    computer_lab: {hallway: 0.5}
    conference_hall: {hallway: 0.25}
    hallway: {double_office: 1.0, hallway: 0.5, kitchen: 0.5, meeting_room: 0.5, professors_office: 1.0, single_office: 1.0}
    robot_lab: {hallway: 0.5}
assertions:
  match: 0.8
  description: 0.8 on the asserted value, 0.2 spread evenly (paper Sec. VI-B)
