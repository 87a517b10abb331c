# Paper environment: matched history, measured input, signed-max input set, the 5 mm W, absolute
# frame (then every method uses only chunks of the pedestrian's own intersection).
reachability:
  history: matched
  input_anchor: history     # the chunks as recorded (base: pedestrian, chosen on SinD)
  # Evaluated intersections: the SinD sample's two with history, and the demo's. (Tianjin holds only
  # the held-out scenario tracks; in CV its tracks must not join the fold pool.)
  intersections: [Changchun, Chongqing, Demo]
  options:
    noise: paper               # W = <0, [0.005; 0.005]>
    input_set: signed_max      # U_k half-widths = max_i u_i[k] (the reference code)
    input_definition: measured # u = the measured velocity
    frame: absolute
