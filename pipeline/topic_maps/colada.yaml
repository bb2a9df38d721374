# Topic map for colada's own recordings (recorders/mcap_writer.py).
# Each dataset feature names the MCAP topic that feeds it, the schemas accepted on that topic and,
# for vectors, the field to read. fps/robot_type left out: they come from the episode metadata.
name: colada
features:
  observation.state:
    topic: /joint_states
    schema: [foxglove.JointStates]
    field: position          # position | velocity | effort
  action:
    topic: /action
    schema: [colada.JointPositionAction]
    field: position          # JSON field (dotted path); entry names come from the message's "names"
    names_field: names
  observation.environment_state:
    topic: /environment_state
    schema: [colada.EnvironmentState]
    field: values
  observation.images.front:
    topic: /camera/front
    schema: [foxglove.RawImage, foxglove.CompressedImage]
  observation.images.top:
    topic: /camera/top
    schema: [foxglove.RawImage, foxglove.CompressedImage]
  observation.images.wrist:
    topic: /camera/wrist
    schema: [foxglove.RawImage, foxglove.CompressedImage]
