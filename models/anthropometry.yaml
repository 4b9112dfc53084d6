# Human arm segments added to the exoskeleton links, after D. A. Winter, "Biomechanics and
# Motor Control of Human Movement", 4th ed., Table 4.1.
#   link:              the exoskeleton link the segment is strapped to (it moves with it)
#   mass_fraction:     segment mass / body mass
#   com_fraction:      distance of the segment's centre of mass from the link's proximal
#                      joint / link length (the exoskeleton is adjusted to the subject, so
#                      the upper arm spans shoulder-elbow and the forearm elbow-handle)
#   gyration_fraction: radius of gyration about the segment's centre of mass / link length
# The hand grips the handle: its centre of mass is at the handle (com_fraction 1); its radius
# of gyration, 0.297 x a 0.19 m hand, is 0.2 of the 0.28 m forearm link.
upper_arm: {link: upper_arm, mass_fraction: 0.028, com_fraction: 0.436, gyration_fraction: 0.322}
forearm: {link: forearm, mass_fraction: 0.016, com_fraction: 0.430, gyration_fraction: 0.303}
hand: {link: forearm, mass_fraction: 0.006, com_fraction: 1.0, gyration_fraction: 0.2}
