# Topic map for colada recordings made without cameras (a state-only kitchen, e.g. DAgger rollouts of a
# policy that reads no camera, `colada dagger`): the colada map less its images.
name: colada_state
features:
  observation.state:
    topic: /joint_states
    schema: [foxglove.JointStates]
    field: position
  action:
    topic: /action
    schema: [colada.JointPositionAction]
    field: position
    names_field: names
  observation.environment_state:
    topic: /environment_state
    schema: [colada.EnvironmentState]
    field: values
