"""The leaderboard, by phase: validate and store submissions (:mod:`~pvr_gym.board.validate`), their rows
(:mod:`~pvr_gym.board.rows`), the pages (:mod:`~pvr_gym.board.render`) and the build
(:mod:`~pvr_gym.board.leaderboard`); its file locations (:mod:`~pvr_gym.board.files`); verification,
rechecks and CI's audit (:mod:`~pvr_gym.board.verify`, :mod:`~pvr_gym.board.verification_record`)."""
