# geods lasa — the LASA handwriting benchmark (30 shapes x EF/1st/2nd/latent 1st x 3 seeds + grid stability):
#   geods lasa [profile=quick] [lasa.lasa.shapes=[Angle,Sshape]] [sweep.n_jobs=2]
# The same command as geods reproduce with tables=[lasa]; output runs/tables/<timestamp>_lasa/.
defaults:
  - reproduce
  - _self_

tables: [lasa]
name: lasa
