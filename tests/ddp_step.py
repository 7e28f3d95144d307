"""Run by test_training_ddp.py: one epoch of DDP training on two CPU processes (gloo).

Each rank writes its weights and batch-norm statistics after training, the rate of each
optimizer group at every step, a digest of its weights after each step and the schedule's total
(Lightning's estimated_stepping_batches) to OUT/rank<r>.pt.
Usage: python ddp_step.py DATA_ROOT OUT [NODES]: one node, two devices (Lightning starts the second
process); NODES 2: this process is the one device of node NODE_RANK (with MASTER_ADDR, MASTER_PORT and
LOCAL_RANK=0 in the environment, as torchrun or SLURM set them).
"""

import hashlib
import sys
from pathlib import Path

import lightning as L
import torch

from wasr.training.config import load_config
from wasr.models import Preprocess, get_config
from wasr.training.data import TrainingSet, WaSRData
from wasr.data.datasets import MaSTr1325
from wasr.training.module import WaSRTraining
from wasr.training.sync_bn import synchronise_batch_norm


class Dump(L.Callback):
    def __init__(self):
        self.rates, self.digests = [], []

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        self.rates.append([group["lr"] for group in trainer.optimizers[0].param_groups])

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        digest = hashlib.sha256()
        for value in module.model.state_dict().values():
            digest.update(value.detach().contiguous().numpy().tobytes())
        self.digests.append(digest.hexdigest())

    def on_train_end(self, trainer, module):
        state = {k: v.detach().clone() for k, v in module.model.state_dict().items()}
        sync = [type(m).__name__ for m in module.model.modules() if "BatchNorm" in type(m).__name__]
        torch.save({"state": state, "batchnorm_types": sorted(set(sync)), "rates": torch.tensor(self.rates),
                    "digests": self.digests, "world_size": trainer.world_size, "num_nodes": trainer.num_nodes,
                    "total": int(trainer.estimated_stepping_batches)},
                   Path(sys.argv[2]) / f"rank{trainer.global_rank}.pt")


def main():
    root, out = sys.argv[1], Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(None, [f"data.train.root={root}", "model.name=wasr_resnet18_imu",
                                "model.backbone_weights=null", "data.batch_size=1", "data.workers=0",
                                "augment.recipe=none", "optim.lr=1.0e-4", "optim.schedule=step", "trainer.epochs=1"])
    L.seed_everything(0, verbose=False)
    module = WaSRTraining(config)
    train = TrainingSet(MaSTr1325(root, imu=True), Preprocess(get_config("wasr_resnet18_imu"), (64, 48)), None, 0)
    data = WaSRData(config, train, None, module.progress)
    nodes = int(sys.argv[3]) if len(sys.argv) > 3 else 1  # not NODE_RANK: Lightning sets it for the process it starts
    trainer = L.Trainer(accelerator="cpu", devices=2 // nodes, num_nodes=nodes, strategy="ddp", max_epochs=1,
                        use_distributed_sampler=False, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[Dump()])
    module.model = synchronise_batch_norm(module.model, on_cpu=True)  # what wasr train does for sync_batchnorm
    trainer.fit(module, datamodule=data)


if __name__ == "__main__":
    main()
