# Every right-hand punch the detector finds in a take (motionlatent.experiments.
# load_all_punches), not only the three that differ most in height: the punch leave-one-out's
# data. The CMU excerpt ships with the package; the Bandai take
# (dataset.path.name=dataset-1_punch_normal_002.bvh) is read from $MOTIONLATENT_MOCAP_DIR.
_target_: motionlatent.experiments.load_all_punches
path:
  _target_: motionlatent.data.mocap_file
  name: cmu_14_03_excerpt.bvh
hand: right
