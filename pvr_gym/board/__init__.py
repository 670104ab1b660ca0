"""The leaderboard: validation and the built board (:mod:`~pvr_gym.board.leaderboard`), its file locations
(:mod:`~pvr_gym.board.files`), verification of submissions and rechecks (:mod:`~pvr_gym.board.verify`,
:mod:`~pvr_gym.board.verification_record`)."""
