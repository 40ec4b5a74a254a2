from sb3_aacher.aacher.aacher import AACHER
from sb3_aacher.aacher.policies import AACHERPolicy, MlpPolicy, MultiInputPolicy

__all__ = ["AACHER", "AACHERPolicy", "MlpPolicy", "MultiInputPolicy"]
