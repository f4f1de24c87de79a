# Sourced by the bundled models' recipes: records the 14 training datasets (7 tasks x seed sets 0.. and 1000..)
# that are absent under $DATA and fills ids / roots for train-model's --repo-ids / --roots. Needs PY and DATA.
TASKS="coordinated_lift_ball coordinated_lift_tray coordinated_push_box dual_push_buttons bimanual_straighten_rope lift_drawer push_block"
ids=(); roots=()
for t in $TASKS; do
  for set in train train2; do
    if [ ! -f "$DATA/${set}_$t/meta/info.json" ]; then
      seed=0; [ $set = train2 ] && seed=1000
      $PY -m lerobot_dcoda.cli.main record --task $t --num-episodes 6 --seed $seed --repo-id local/${set}_$t --root "$DATA/${set}_$t"
    fi
    ids+=("local/${set}_$t"); roots+=("$DATA/${set}_$t")
  done
done
