# A drawn setpoint (thesis Section 5.5: "organically drawn" paths): a square with rounded
# corners from configs/paths/rounded_square.csv, traced once every 8 s by the feed-forward
# controller. Run from the repository root:
#   ballplate simulate configs/paths/rounded_square_8s.yaml
setpoint: {kind: path, file: configs/paths/rounded_square.csv, period: 8.0}
controller: {kind: feedforward}
