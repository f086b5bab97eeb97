#!/usr/bin/python3
"""The Python peer of bench/train: the loop a researcher would write in PyTorch for the same shapes.

LoRA fine-tuning step of the sequence part (temporal transformer + GMM head, rank-r adapters on q, v, ff1,
ff2, base frozen) and one OMLA meta-iteration (meta_batch tasks, each: one inner SGD step on the adapter
with create_graph=True, the query loss through it, backward; outer AdamW). Prints one JSON line.
Run with Debian's python3-torch: /usr/bin/python3 python_peer.py --case finetune --threads 1 ...
"""
import argparse, json, math, time
import torch
import torch.nn.functional as F

p = argparse.ArgumentParser()
p.add_argument("--case", choices=["finetune", "meta"], required=True)
p.add_argument("--threads", type=int, default=1)
p.add_argument("--seconds", type=float, default=2.0)
for k, v in dict(embed=32, layers=2, heads=2, head_dim=16, mlp=64, head_hidden=128, text_dim=128, frame_tokens=2,
                 history=10, rank=32, batch=32, support=5, meta_batch=4, train_windows=5, modes=5, action_dim=7).items():
    p.add_argument("--" + k.replace("_", "-"), type=int, default=v)
a = p.parse_args()
torch.set_num_threads(a.threads)
torch.manual_seed(0)
D, L, H, HD, M, HH, E, FT, C, R, K, A = (a.embed, a.layers, a.heads, a.head_dim, a.mlp, a.head_hidden, a.text_dim,
                                         a.frame_tokens, a.history, a.rank, a.modes, a.action_dim)
S = 2 + FT  # tokens per step
DROP = 0.1  # attention, residual and FF dropout, training mode (as the C++ model)


def lin(i, o, bias=True):
    w = torch.randn(o, i) / math.sqrt(i)
    return [w, torch.zeros(o) if bias else None]


base = {"task": lin(E, D), "act": torch.randn(D) * 0.02, "ln_f": [torch.ones(D), torch.zeros(D)],
        "layers": [], "head": [lin(D, HH), lin(HH, HH), lin(HH, HH)],
        "means": lin(HH, K * A), "std": lin(HH, K * A), "logits": lin(HH, K)}
for _ in range(L):
    base["layers"].append({"ln1": [torch.ones(D), torch.zeros(D)], "ln2": [torch.ones(D), torch.zeros(D)],
                           "q": lin(D, H * HD, False), "k": lin(D, H * HD, False), "v": lin(D, H * HD, False),
                           "out": lin(H * HD, D), "ff1": lin(D, M), "ff2": lin(M, D)})
slots = []  # (layer, kind, in, out)
for i in range(L):
    slots += [(i, "q", D, H * HD), (i, "v", D, H * HD), (i, "ff1", D, M), (i, "ff2", M, D)]


def new_adapter():
    ps = []
    for (_, _, i, o) in slots:
        ps += [(torch.rand(R, i) * 2 - 1) / math.sqrt(i), torch.zeros(o, R)]
    return [t.requires_grad_() for t in ps]


# sinusoidal step positions and the block-causal mask
pos = torch.zeros(C, D)
t = torch.arange(C).float()[:, None]
div = torch.exp(torch.arange(0, D, 2).float() * (-math.log(10000.0) / D))
pos[:, 0::2], pos[:, 1::2] = torch.sin(t * div), torch.cos(t * div)
step_of = torch.arange(C * S) // S
mask = step_of[None, :] <= step_of[:, None]  # (CS, CS) true = may attend


def forward(tokens, task, adapter):
    B = tokens.shape[0]
    scaling = 1.0
    ad = {}
    for n, (i, kind, _, _) in enumerate(slots):
        ad[(i, kind)] = (adapter[2 * n], adapter[2 * n + 1])

    def ll(x, w, i, kind):
        y = F.linear(x, w[0], w[1])
        if (i, kind) in ad:
            A_, B_ = ad[(i, kind)]
            y = y + scaling * F.linear(F.linear(x, A_), B_)
        return y

    task_tok = F.linear(task, *base["task"])[:, None, None, :].expand(B, C, 1, D)
    act = base["act"].expand(B, C, 1, D)
    x = torch.cat([act, task_tok, tokens], 2) + pos[None, :, None, :]
    x = x.reshape(B, C * S, D)
    for i, l in enumerate(base["layers"]):
        h = F.layer_norm(x, (D,), *l["ln1"])
        q = ll(h, l["q"], i, "q").view(B, -1, H, HD).transpose(1, 2)
        k = F.linear(h, l["k"][0]).view(B, -1, H, HD).transpose(1, 2)
        v = ll(h, l["v"], i, "v").view(B, -1, H, HD).transpose(1, 2)
        att = (q @ k.transpose(-1, -2)) / math.sqrt(HD)
        att = F.dropout(att.masked_fill(~mask, float("-inf")).softmax(-1), DROP, True)
        o = (att @ v).transpose(1, 2).reshape(B, -1, H * HD)
        x = x + F.dropout(F.linear(o, *l["out"]), DROP, True)
        h = F.layer_norm(x, (D,), *l["ln2"])
        x = x + F.dropout(ll(F.dropout(F.gelu(ll(h, l["ff1"], i, "ff1")), DROP, True), l["ff2"], i, "ff2"), DROP, True)
    x = F.layer_norm(x, (D,), *base["ln_f"]).view(B, C, S, D)[:, :, 0]
    h = F.relu(F.linear(x, *base["head"][0]))
    h = F.relu(F.linear(h, *base["head"][1]))
    h = F.linear(h, *base["head"][2])
    means = torch.tanh(F.linear(h, *base["means"])).view(B, C, K, A)
    stds = F.softplus(F.linear(h, *base["std"])).view(B, C, K, A) + 1e-4
    logits = F.linear(h, *base["logits"])
    return means, stds, logits


def bc_loss(out, actions):
    means, stds, logits = out
    comp = torch.distributions.Independent(torch.distributions.Normal(means, stds), 1)
    lp = comp.log_prob(actions[:, :, None, :]) + torch.log_softmax(logits, -1)
    return -torch.logsumexp(lp, -1).mean()


def batch(n):
    return torch.randn(n, C, FT, D), torch.randn(n, E), torch.rand(n, C, A) * 1.6 - 0.8


def timed(step, seconds):
    step()
    n, t0 = 0, time.perf_counter()
    while n < 3 or time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return (time.perf_counter() - t0) / n


adapter = new_adapter()
if a.case == "finetune":
    opt = torch.optim.AdamW(adapter, lr=3e-4, weight_decay=1e-4)
    tok, task, act = batch(a.batch)

    def step():
        opt.zero_grad()
        bc_loss(forward(tok, task, adapter), act).backward()
        torch.nn.utils.clip_grad_norm_(adapter, 100.0)
        opt.step()
    s = timed(step, a.seconds)
    print(json.dumps({"case": "finetune", "threads": a.threads, "s_per_step": s, "windows_per_s": a.batch / s}))
else:
    lrs = [torch.tensor(0.4, requires_grad=True) for _ in adapter]
    opt = torch.optim.AdamW([{"params": adapter}, {"params": lrs, "weight_decay": 0.0}], lr=1e-4, weight_decay=1e-4)
    tasks = [(batch(a.train_windows), batch(1)) for _ in range(a.meta_batch)]

    def step():
        opt.zero_grad()
        for (tr, val) in tasks:
            ltr = bc_loss(forward(tr[0], tr[1], adapter), tr[2])
            g = torch.autograd.grad(ltr, adapter, create_graph=True)
            u = [p_ - l_ * g_ for p_, l_, g_ in zip(adapter, lrs, g)]
            (bc_loss(forward(val[0], val[1], u), val[2]) / len(tasks)).backward()
        torch.nn.utils.clip_grad_norm_(adapter + lrs, 100.0)
        opt.step()
    s = timed(step, a.seconds)
    print(json.dumps({"case": "meta", "threads": a.threads, "s_per_iter": s, "iters_per_s": 1.0 / s}))
