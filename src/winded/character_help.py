"""What each character field means, in one line: the CLI's --help text and the Blender add-on's
tooltips.  Imports nothing, so `winded --help` stays light (winded.character needs numpy)."""

FIELD_HELP = {
    "age": "Age, years [10-100]. Default 30.",
    "sex": "female, male or unspecified (default).",
    "height": "Height, m; rescales the motion. Default: the skeleton's.",
    "mass": "Body mass, kg. Default 70.",
    "training_level": "Firstbeat activity class 0-10. Default 5.",
    "hr_rest": "Resting HR override, bpm.",
    "hr_max": "Maximal HR override, bpm.",
    "vo2max": "VO2max override, ml/kg/min.",
    "expressiveness": "Four numbers 'stretch,open,squint,brows' (1 = as predicted).",
    "load_left": "Mass in the left hand, kg.",
    "load_right": "Mass in the right hand, kg.",
    "load_back": "Mass on the back, kg.",
    "heart_model": "improved (default) or paper.",
    "engine": "Expression engine: 'rules' (default) or a trained face-model JSON file.",
    "seed": "Seed of the random events (puffs, gulps).",
}
