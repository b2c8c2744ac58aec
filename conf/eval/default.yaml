# docs/design.md §4. paper_text: the paper's formulas; paper_code: what the authors' code computed.
convention: paper_code     # paper_code | paper_text
dt: 0.01                   # rollout step for DTWD
horizon: 20.0              # rollout length in seconds
substeps: 1                # integrator steps per sample (each dt/substeps); >1 where a steep psi makes the step blow up
figures: true
grid: 25                   # streamline/heat-map grid resolution per axis
system: trained            # the test rollouts: trained | deployed (the deploy group's form: a first order with its speed floor)
check_grid: 10             # grid-start check: about check_grid^2 starts in any dimension (round(check_grid^(2/d)) per axis)
                           # over the data box enlarged by check_margin; the share
check_margin: 0.3          # within check_tol x the data's extent of x* after check_horizon s, for the plain system and its
check_tol: 0.01            # deployed form (the deploy group; docs/design.md §2.6); check_grid 0: off
check_horizon: 300.0
