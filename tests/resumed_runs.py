"""A run stopped after epoch 2 and resumed, beside the same run never stopped: what the resume
tests of the checkpoint and of the overlapped epoch compare."""

from wdodge.sac import logs, trainer


def straight_and_resumed(learner, tmp_path, epochs: int = 4) -> tuple[list[dict], list[dict]]:
  """The progress rows of a run of ``epochs`` epochs of 80 env samples with ``learner()`` (a
  fresh Learner each call), and of the same run stopped after epoch 2 and resumed."""

  def run(directory, epochs, resume=False):
    run_config = trainer.RunConfig(epochs=epochs, samples_per_epoch=80, checkpoint_every=1, progress=False,
                                   resume=resume)  # fmt: skip
    trainer.train(learner(), run_config, directory, seed=0, config={}, title="t")
    return logs.read_csv(directory / logs.CSV_NAME)

  straight = run(tmp_path / "straight", epochs)
  run(tmp_path / "resumed", 2)
  return straight, run(tmp_path / "resumed", epochs, resume=True)
