# docs/design.md §4. paper_text: the paper's formulas; paper_code: what the authors' code computed.
convention: paper_code     # paper_code | paper_text
dt: 0.01                   # rollout step for DTWD
horizon: 20.0              # rollout length in seconds
substeps: 1                # integrator steps per sample (each dt/substeps); >1 where a steep psi makes the step blow up
figures: true
grid: 25                   # streamline/heat-map grid resolution per axis
speed_floor: null          # first-order runs: e.g. 0.02 evaluates the same paths never slower than 0.02 |K(x - x*)|
