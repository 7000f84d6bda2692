# Discrete DMP whose forcing is mapped by the similarity (rotation + uniform scale) taking the
# demonstrated displacement g - z0 to the new one: axis-free, so a latent axis the
# demonstration barely moves along cannot multiply its excursion (the scaled form's per-axis
# ratio can; see motionlatent.dmp.DiscreteDMP and the generalisation results).
_target_: motionlatent.dmp.DiscreteDMP
num_basis: 50
a_v: 25.0
scale_forcing: similarity
