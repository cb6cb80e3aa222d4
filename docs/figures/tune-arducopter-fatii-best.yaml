# gcs tune: the best of the study, tracking_error_m.settled_rms = 2.64632 over floods [0, 1, 2]
# the reference {'controller.k': 4} on the same floods: 7.48786
# held-out floods [100, 101, 102]: 2.63594 (the reference {'controller.k': 4}: 7.30448)
# with fleet-ardupilot-sitl.yaml and set {'controller.kind': 'fatii'}; merge into a fleet file, or pass each as --set
controller:
  k: 1.182502712941598
  basis:
    period: 38.187212117689675
    amplitude: 0.0355012490675611
