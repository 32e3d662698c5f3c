# IK baseline (ResPilot paper Appendix B): each robot fingertip placed at the human's fingertip
# position in the palm frame (orientation ignored), one IK problem per finger, no scaling.
method: ik
regularization: 1.0e-4      # lambda [m^2/rad^2] of ||q_f - q_ref||^2: a 0.1 rad move costs as much as 1 mm of tip error;
                            # makes the 4-joint / 3-coordinate finger problems well posed
regularize_toward: previous # previous (q_ref = last output: a proximal term, no bias at a held pose) or zero
time_budget_ms: 100         # per-frame cap, as HKVM's; null for none
separate_solves: false      # false: all fingers in one block-diagonal solve (same minimisers, one kinematics pass
                            # per evaluation); true: one solve per finger, the paper's formulation done literally
newton: {decrease_tol: 1.0e-12, gradient_tol: 1.0e-10, max_evals: 30}   # cost in m^2, gradient in m^2/rad
human_hand: {length_m: 0.19, breadth_m: 0.085}   # human model for frames that carry only glove angles
human_origin_m: null   # the human wrist in the robot palm frame [m]; null: at the robot keypoint paired with the
                       # human wrist (Allegro: its virtual wrist 0.095 m below the palm), palms aligned
