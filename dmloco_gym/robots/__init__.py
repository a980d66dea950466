"""Robot models: constants and MuJoCo model builders."""
